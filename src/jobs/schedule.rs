//! Files training runs on a cron expression or an interval, when enough CPs changed.

use std::time::Duration;

use chrono::Utc;

use super::runner::Jobs;
use crate::config::ScheduleSettings;
use crate::domain::{Actor, RunOverrides, Trigger};
use crate::store::StoreError;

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

    fn until_next(&self) -> Duration {
        match self {
            Self::Interval(every) => *every,
            Self::Cron(cron) => {
                let now = Utc::now();
                cron.find_next_occurrence(&now, false)
                    .ok()
                    .and_then(|next| (next - now).to_std().ok())
                    .unwrap_or(Duration::from_secs(60))
            }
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
            tokio::time::sleep(every.until_next()).await;
            match tick(&jobs, settings.min_new_cps).await {
                Ok(Some(reason)) => tracing::info!(%reason, "scheduled training skipped"),
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e.with_causes(), "scheduled training not filed"),
            }
        }
    }))
}

/// Files a run unless one is pending or too few CPs changed; says why when it does not.
async fn tick(jobs: &Jobs, min_new_cps: u64) -> Result<Option<String>, StoreError> {
    if let Some(busy) = jobs.busy_with() {
        return Ok(Some(format!("run {busy} is still queued or running")));
    }
    let store = jobs.store();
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
