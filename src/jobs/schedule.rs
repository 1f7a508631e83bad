//! Files training runs on a cron expression or an interval, when enough CPs changed: once
//! per period across all replicas, whichever takes the period's lease.

use std::time::Duration;

use chrono::{DateTime, Utc};

use super::runner::Jobs;
use crate::config::ScheduleSettings;
use crate::domain::{Actor, RunOverrides, Trigger, lease_names};
use crate::store::{self, StoreError};

enum Every {
    Interval(Duration),
    Cron(Box<croner::Cron>),
}

impl Every {
    fn from_settings(settings: &ScheduleSettings) -> Option<Self> {
        if !settings.cron.trim().is_empty() {
            // Settings validation already parsed it.
            let cron = croner::Cron::new(&settings.cron)
                .with_seconds_required()
                .parse()
                .ok()?;
            return Some(Self::Cron(Box::new(cron)));
        }
        (settings.interval_secs > 0)
            .then(|| Self::Interval(Duration::from_secs(settings.interval_secs)))
    }

    /// The first period boundary after `now`. Interval periods are aligned to multiples
    /// of the interval since the Unix epoch, so every replica agrees on them.
    fn next_after(&self, now: DateTime<Utc>) -> DateTime<Utc> {
        match self {
            Self::Interval(every) => {
                let every = every.as_millis().max(1) as i64;
                let next = (now.timestamp_millis() / every + 1) * every;
                DateTime::from_timestamp_millis(next).unwrap_or(now)
            }
            Self::Cron(cron) => cron
                .find_next_occurrence(&now, false)
                .unwrap_or(now + chrono::Duration::seconds(60)),
        }
    }
}

/// Starts the schedule, if one is configured.
pub fn spawn_schedule(jobs: Jobs) -> Option<tokio::task::JoinHandle<()>> {
    let settings = jobs.settings().schedule.clone();
    let every = Every::from_settings(&settings)?;
    tracing::info!(cron = %settings.cron, interval_secs = settings.interval_secs, min_new_cps = settings.min_new_cps, "training schedule on");
    Some(tokio::spawn(async move {
        loop {
            let now = Utc::now();
            let boundary = every.next_after(now);
            let wait = (boundary - now).to_std().unwrap_or_default();
            tokio::time::sleep(wait).await;
            // The period's lease lasts until just before the next boundary, so the replica
            // that takes it is the only one to file this period's run.
            let until = every.next_after(boundary) - (every.next_after(boundary) - boundary) / 10;
            match tick(&jobs, settings.min_new_cps, until).await {
                Ok(Some(reason)) => tracing::info!(%reason, "scheduled training skipped"),
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e.with_causes(), "scheduled training not filed"),
            }
        }
    }))
}

/// Files a run unless another replica filed this period's, one is pending, or too few CPs
/// changed; says why when it does not.
async fn tick(
    jobs: &Jobs,
    min_new_cps: u64,
    period_ends: DateTime<Utc>,
) -> Result<Option<String>, StoreError> {
    let store = jobs.store();
    let now = store::now();
    if !store
        .acquire_lease(lease_names::SCHEDULE, jobs.replica(), now, period_ends)
        .await?
    {
        return Ok(Some("another replica took this period".into()));
    }
    if let Some(busy) = jobs.busy_with().await? {
        return Ok(Some(format!("run {busy} is still queued or running")));
    }
    let since = store
        .latest_succeeded_run()
        .await?
        .and_then(|run| run.change_seq)
        .unwrap_or(0);
    let changed = store.changes_since(since).await?.changes.len() as u64;
    if changed < min_new_cps {
        return Ok(Some(format!(
            "{changed} CPs changed since the last run; {min_new_cps} needed"
        )));
    }
    jobs.submit(
        Trigger::Schedule,
        RunOverrides::default(),
        &Actor::system("schedule"),
    )
    .await
    .map_err(|e| StoreError::Unavailable(e.to_string()))?;
    Ok(None)
}
