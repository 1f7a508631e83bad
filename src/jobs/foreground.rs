//! A run executed in the calling process, as `cpmem train` does. It waits for the training
//! lease like a replica, so it never trains beside a service's run, and is recorded in the
//! run store (`trigger: cli`) with its progress. It can be cancelled from the API, and it
//! ends as a queued run would, automatic activation included.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use uuid::Uuid;

use super::runner::{AbortOnDrop, renew, train_one, train_to_the_end};
use super::trainer::Trainer;
use crate::config::TrainingSettings;
use crate::domain::{Actor, Lease, RunOverrides, RunProgress, TrainingRun, Trigger, lease_names};
use crate::ml::graph::Wiring;
use crate::ml::run::RunReport;
use crate::store::{self, Store, StoreError};

/// How often a foreground run asks for the training lease while a replica holds it.
const LEASE_RETRY: Duration = Duration::from_secs(1);

/// One run in this process: what it trains with and how it reports.
pub struct ForegroundRun<'a> {
    pub store: Arc<dyn Store>,
    pub trainer: Arc<dyn Trainer>,
    pub settings: &'a TrainingSettings,
    /// This process's name on the lease and the run; unlike any service replica's, so no
    /// replica takes the run for one it lost itself.
    pub holder: String,
    pub overrides: RunOverrides,
    pub wiring: Wiring,
    /// The latest progress, for the caller to show.
    pub progress: Arc<Mutex<RunProgress>>,
    /// Set to stop the run (it is then recorded `cancelled`).
    pub cancel: Arc<AtomicBool>,
}

impl ForegroundRun<'_> {
    /// Executes the run to its end and returns it as recorded, with its report when it
    /// succeeded. `waiting` is told once when the lease is held elsewhere and this run waits
    /// for it.
    pub async fn execute(
        self,
        waiting: impl FnOnce(&Lease),
    ) -> Result<(TrainingRun, Option<RunReport>), StoreError> {
        let store = self.store.as_ref();
        let ttl = chrono::Duration::seconds(self.settings.lease_secs as i64);
        let mut waiting = Some(waiting);
        loop {
            let now = store::now();
            if store
                .acquire_lease(lease_names::TRAINING, &self.holder, now, now + ttl)
                .await?
            {
                break;
            }
            if waiting.is_some()
                && let Some(lease) = store.lease(lease_names::TRAINING).await?
                && let Some(tell) = waiting.take()
            {
                tell(&lease);
            }
            tokio::time::sleep(LEASE_RETRY).await;
        }
        let executed = self.execute_leased(ttl).await;
        if let Err(e) = store
            .release_lease(lease_names::TRAINING, &self.holder)
            .await
        {
            tracing::warn!(error = %e.with_causes(), "training lease not released; it runs out by itself");
        }
        let (id, report) = executed?;
        Ok((store.get_run(id).await?, report))
    }

    async fn execute_leased(
        &self,
        ttl: chrono::Duration,
    ) -> Result<(Uuid, Option<RunReport>), StoreError> {
        let store = self.store.as_ref();
        let now = store::now();
        let mut run = TrainingRun::queued(Trigger::Cli, "cli", self.overrides, now);
        run.start(&self.holder, now);
        store.create_run(&run, &Actor::cli()).await?;
        let id = run.id;
        let lost = Arc::new(AtomicBool::new(false));
        let _renewer = AbortOnDrop(tokio::spawn(renew(
            self.store.clone(),
            self.holder.clone(),
            ttl,
            id,
            self.cancel.clone(),
            lost.clone(),
        )));
        let trainer = self.trainer.clone();
        // The blocking pool, not a runtime worker: the lease renewal must keep running.
        let dispatch = move |assignment| {
            tokio::task::spawn_blocking(move || train_one(trainer.as_ref(), assignment));
        };
        let report = train_to_the_end(
            store,
            self.settings,
            run,
            Instant::now(),
            dispatch,
            self.wiring,
            &self.cancel,
            &lost,
            &self.progress,
        )
        .await?;
        Ok((id, report))
    }
}
