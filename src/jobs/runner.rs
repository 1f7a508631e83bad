//! The queue and its one worker thread.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::runtime::Handle;
use uuid::Uuid;

use super::activation;
use super::trainer::{TrainError, Trainer, TrainingJob};
use crate::config::{ActivationPolicy, TrainingSettings, WhenBusy};
use crate::domain::{
    Actor, Encoder, Pattern, RunOverrides, RunPhase, RunProgress, RunStatus, Status, TrainingRun,
    Trigger, lease_names,
};
use crate::store::{self, PatternFilter, Store, StoreError};

/// How often a running run's progress is written to the store (readers on this replica
/// see every epoch through [`Jobs::live_progress`]).
const PERSIST_EVERY: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum SubmitError {
    #[error(
        "run {0} is already queued or running; this service is configured to refuse a second one"
    )]
    Busy(Uuid),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Cheap to clone; every clone drives the same queue.
#[derive(Clone)]
pub struct Jobs {
    inner: Arc<Inner>,
}

struct Inner {
    store: Arc<dyn Store>,
    trainer: Arc<dyn Trainer>,
    settings: TrainingSettings,
    /// This process's name on the leases it takes and the runs it executes.
    replica: String,
    state: Mutex<QueueState>,
    /// A run was filed here: look now, not at the next poll.
    filed: tokio::sync::Notify,
    /// Serialises submissions so the busy check and the insert are one step (on this
    /// replica; see `when_busy` in the README for what replicas racing each other do).
    submit: tokio::sync::Mutex<()>,
    runtime: Handle,
}

#[derive(Default)]
struct QueueState {
    running: Option<Running>,
}

/// A run for the training thread to execute, and where to say it is done.
type Assignment = (Uuid, tokio::sync::oneshot::Sender<()>);

struct Running {
    id: Uuid,
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<RunProgress>>,
}

impl Jobs {
    /// Marks runs an earlier process left unfinished as `interrupted` (at once on a store
    /// only this process uses; on a shared one, once their lease has run out), then starts
    /// the worker thread. Must be called inside the tokio runtime.
    pub async fn start(
        store: Arc<dyn Store>,
        trainer: Arc<dyn Trainer>,
        settings: TrainingSettings,
        replica: String,
    ) -> Result<Self, StoreError> {
        if !store.shared() {
            let interrupted = store.interrupt_unfinished().await?;
            if interrupted > 0 {
                tracing::warn!(
                    interrupted,
                    "training runs of an earlier process marked failed (interrupted)"
                );
            }
        }
        let inner = Arc::new(Inner {
            store,
            trainer,
            settings,
            replica,
            state: Mutex::new(QueueState::default()),
            filed: tokio::sync::Notify::new(),
            submit: tokio::sync::Mutex::new(()),
            runtime: Handle::current(),
        });
        // The queue is looked after on the runtime (it stops with it); the training thread
        // only computes the runs it is handed, and ends when the queue task has gone.
        let (assign, assignments) = mpsc::channel::<Assignment>();
        let worker = inner.clone();
        std::thread::Builder::new()
            .name("cpmem-training".into())
            .spawn(move || {
                yield_cpu_to_requests();
                for (id, done) in assignments {
                    let executed =
                        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                            worker.execute_leased(id)
                        }));
                    if executed.is_err() {
                        tracing::error!(run = %id, "training run panicked outside training; see the log above");
                        worker.lock().running = None;
                    }
                    let _ = done.send(());
                }
            })
            .expect("the training thread starts");
        tokio::spawn(inner.clone().look_after_the_queue(assign));
        Ok(Self { inner })
    }

    pub fn store(&self) -> &Arc<dyn Store> {
        &self.inner.store
    }

    pub fn settings(&self) -> &TrainingSettings {
        &self.inner.settings
    }

    pub fn replica(&self) -> &str {
        &self.inner.replica
    }

    /// Whether runs with `encoder` can train here; the message says what to fix.
    pub fn ready(&self, encoder: Encoder) -> Result<(), String> {
        self.inner.trainer.check(encoder)
    }

    /// Files a run; it starts when the ones before it are done, on whichever replica
    /// takes the training lease first.
    pub async fn submit(
        &self,
        trigger: Trigger,
        overrides: RunOverrides,
        actor: &Actor,
    ) -> Result<TrainingRun, SubmitError> {
        let _serial = self.inner.submit.lock().await;
        if self.inner.settings.when_busy == WhenBusy::Reject
            && let Some(busy) = self.busy_with().await?
        {
            return Err(SubmitError::Busy(busy));
        }
        let run = TrainingRun::queued(trigger, &actor.name, overrides, store::now());
        self.inner.store.create_run(&run, actor).await?;
        self.inner.filed.notify_one();
        tracing::info!(run = %run.id, ?trigger, "training run queued");
        Ok(run)
    }

    /// The run any replica is running or will run next, if any.
    pub async fn busy_with(&self) -> Result<Option<Uuid>, StoreError> {
        let unfinished = self.inner.store.unfinished_runs().await?;
        Ok(unfinished
            .iter()
            .find(|run| run.status == RunStatus::Running)
            .or(unfinished.first())
            .map(|run| run.id))
    }

    /// Progress of the run this process is running, fresher than the stored one.
    pub fn live_progress(&self, id: Uuid) -> Option<RunProgress> {
        let state = self.inner.lock();
        let running = state.running.as_ref().filter(|r| r.id == id)?;
        let progress = running.progress.lock().expect("progress lock").clone();
        Some(progress)
    }

    /// Cancels a queued run at once, or asks the running one to stop (it stops within an
    /// epoch here, within a third of the lease on another replica). Returns the run as it
    /// is now.
    pub async fn cancel(&self, id: Uuid, actor: &Actor) -> Result<TrainingRun, StoreError> {
        let store = self.inner.store.as_ref();
        let mut run = store.get_run(id).await?;
        if run.status == RunStatus::Queued {
            let mut cancelled = run.clone();
            cancelled.finish(
                RunStatus::Cancelled,
                Some(format!("cancelled by {}", actor.name)),
                store::now(),
            );
            cancelled.progress.phase = RunPhase::Cancelled;
            if store.save_run_if(&cancelled, RunStatus::Queued).await? {
                tracing::info!(run = %id, by = %actor.name, "queued training run cancelled");
                return Ok(cancelled);
            }
            // It started meanwhile.
            run = store.get_run(id).await?;
        }
        if run.status.is_finished() {
            return Err(StoreError::Conflict(format!(
                "run {id} has already {}",
                run.status.as_str()
            )));
        }
        let here = {
            let state = self.inner.lock();
            let running = state.running.as_ref().filter(|r| r.id == id);
            running
                .inspect(|r| r.cancel.store(true, Ordering::SeqCst))
                .is_some()
        };
        if !here {
            let now = store::now();
            let until = now + self.inner.lease_ttl() * 2;
            store
                .acquire_lease(&lease_names::cancel(id), &actor.name, now, until)
                .await?;
        }
        tracing::info!(run = %id, by = %actor.name, "training run asked to stop");
        Ok(run)
    }
}

/// How often the worker looks for runs filed on other replicas and for runs whose replica
/// died.
const POLL: Duration = Duration::from_secs(1);

impl Inner {
    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState> {
        self.state.lock().expect("queue lock")
    }

    fn lease_ttl(&self) -> chrono::Duration {
        chrono::Duration::seconds(self.settings.lease_secs as i64)
    }

    async fn look_after_the_queue(self: Arc<Self>, assign: mpsc::Sender<Assignment>) {
        // Only a shared store can get runs from elsewhere, or a replica that died; a store of
        // this process alone needs no polling (its runs wake the queue).
        let poll = if self.store.shared() {
            POLL
        } else {
            Duration::from_secs(3600)
        };
        loop {
            tokio::select! {
                _ = self.filed.notified() => {}
                _ = tokio::time::sleep(poll) => {}
            }
            // Run every run there is before waiting again.
            loop {
                match self.next_round(&assign).await {
                    Ok(true) => continue,
                    Ok(false) => break,
                    Err(e) => {
                        tracing::warn!(error = %e.with_causes(), "training queue not read");
                        break;
                    }
                }
            }
        }
    }

    /// Marks the runs whose replica died `interrupted`, then has the training thread execute
    /// the oldest queued run if this replica gets the training lease. True when it did.
    async fn next_round(&self, assign: &mpsc::Sender<Assignment>) -> Result<bool, StoreError> {
        let store = self.store.as_ref();
        let unfinished = store.unfinished_runs().await?;
        if unfinished.is_empty() {
            return Ok(false);
        }
        let now = store::now();
        let lease = store.lease(lease_names::TRAINING).await?;
        for run in unfinished.iter().filter(|r| r.status == RunStatus::Running) {
            // This replica is not executing anything now, so a run under its own name is
            // one it lost; another replica's is alive while that replica has the lease.
            let alive = run.replica.as_deref().is_some_and(|replica| {
                replica != self.replica && lease.as_ref().is_some_and(|l| l.held_by(replica, now))
            });
            if !alive {
                self.interrupt(run).await?;
            }
        }
        let Some(next) = unfinished.iter().find(|r| r.status == RunStatus::Queued) else {
            return Ok(false);
        };
        let until = now + self.lease_ttl();
        if !store
            .acquire_lease(lease_names::TRAINING, &self.replica, now, until)
            .await?
        {
            return Ok(false); // another replica trains; this one looks again at the next poll
        }
        let (done, executed) = tokio::sync::oneshot::channel();
        if assign.send((next.id, done)).is_ok() {
            let _ = executed.await;
        }
        if let Err(e) = store
            .release_lease(lease_names::TRAINING, &self.replica)
            .await
        {
            tracing::warn!(error = %e.with_causes(), "training lease not released; it runs out by itself");
        }
        Ok(true)
    }

    async fn interrupt(&self, run: &TrainingRun) -> Result<(), StoreError> {
        let mut dead = run.clone();
        dead.finish(RunStatus::Failed, Some("interrupted".into()), store::now());
        dead.progress.phase = RunPhase::Failed;
        if self.store.save_run_if(&dead, RunStatus::Running).await? {
            tracing::warn!(run = %run.id, replica = ?run.replica, "training run marked interrupted: its replica stopped renewing its lease");
        }
        Ok(())
    }

    /// Executes run `id` while holding the training lease, renewing it on the side.
    fn execute_leased(&self, id: Uuid) -> Result<(), StoreError> {
        let cancel = Arc::new(AtomicBool::new(false));
        let lost = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(Mutex::new(RunProgress::default()));
        self.lock().running = Some(Running {
            id,
            cancel: cancel.clone(),
            progress: progress.clone(),
        });
        let _renewer = AbortOnDrop(self.runtime.spawn(renew(
            self.store.clone(),
            self.replica.clone(),
            self.lease_ttl(),
            id,
            cancel.clone(),
            lost.clone(),
        )));
        let executed = self.execute(id, &cancel, &lost, &progress);
        self.lock().running = None;
        if let Err(e) = &executed {
            tracing::error!(run = %id, error = %e.with_causes(), "training run could not be recorded");
        }
        executed
    }

    fn execute(
        &self,
        id: Uuid,
        cancel: &AtomicBool,
        lost: &AtomicBool,
        live: &Mutex<RunProgress>,
    ) -> Result<(), StoreError> {
        let store = self.store.as_ref();
        let rt = &self.runtime;
        let mut run = rt.block_on(store.get_run(id))?;
        let started = Instant::now();
        run.status = RunStatus::Running;
        run.started_at = Some(crate::store::now());
        run.replica = Some(self.replica.clone());
        run.progress = RunProgress {
            phase: RunPhase::Loading,
            ..RunProgress::default()
        };
        *live.lock().expect("progress lock") = run.progress.clone();
        if !rt.block_on(store.save_run_if(&run, RunStatus::Queued))? {
            return Ok(()); // cancelled since it was listed
        }
        // Every later write of this run holds only while it is still running: a replica
        // that found the lease run out may have marked it interrupted meanwhile.
        let save = |run: &TrainingRun| -> Result<bool, StoreError> {
            let saved = rt.block_on(store.save_run_if(run, RunStatus::Running))?;
            if !saved {
                lost.store(true, Ordering::SeqCst);
                tracing::warn!(run = %id, "training run was marked interrupted by another replica; this replica's result is dropped");
            }
            Ok(saved)
        };

        let (patterns, change_seq) = rt.block_on(load_active(store))?;
        run.change_seq = Some(change_seq);
        run.cps = Some(patterns.len() as u32);
        run.timings.insert(
            "load_seconds".into(),
            started.elapsed().as_secs_f64().into(),
        );

        // Progress goes to memory every call and to the store at most once per PERSIST_EVERY.
        let persisted = Mutex::new((Instant::now(), run.clone()));
        let report = |p: RunProgress| {
            *live.lock().expect("progress lock") = p.clone();
            let mut guard = persisted.lock().expect("persist lock");
            if guard.0.elapsed() >= PERSIST_EVERY {
                guard.0 = Instant::now();
                guard.1.progress = p;
                match save(&guard.1) {
                    Ok(true) => {}
                    Ok(false) => cancel.store(true, Ordering::SeqCst),
                    Err(e) => {
                        tracing::warn!(run = %id, error = %e.with_causes(), "progress not saved")
                    }
                }
            }
        };
        let defaults = &self.settings;
        let job = TrainingJob {
            run_id: id,
            patterns: &patterns,
            epochs: run.overrides.epochs.unwrap_or(defaults.epochs),
            seed: run.overrides.seed.unwrap_or(defaults.seed),
            k: run.overrides.k.unwrap_or(defaults.k),
            runs: run.overrides.runs.unwrap_or(defaults.runs),
            encoder: run.overrides.encoder.unwrap_or(defaults.encoder),
            progress: &report,
            cancel,
        };
        let outcome =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.trainer.train(job)));
        run.progress = live.lock().expect("progress lock").clone();
        run.timings.insert(
            "total_seconds".into(),
            started.elapsed().as_secs_f64().into(),
        );

        if lost.load(Ordering::SeqCst) {
            // The lease ran out under it (this process stalled, or the store was away):
            // whoever noticed marks it interrupted; mark it so here if nobody has yet.
            run.progress.phase = RunPhase::Failed;
            run.finish(RunStatus::Failed, Some("interrupted".into()), store::now());
            rt.block_on(store.save_run_if(&run, RunStatus::Running))?;
            return Ok(());
        }
        match outcome {
            Ok(Ok(output)) => {
                for (name, svg) in &output.plots {
                    rt.block_on(store.save_plot(id, name, svg))?;
                }
                for (phase, seconds) in output.timings {
                    run.timings.insert(phase, seconds.into());
                }
                run.result = Some(output.report);
                run.selected_cps = output.selected_cps;
                run.embeddings = output.embeddings;
                run.progress.phase = RunPhase::Done;
                run.finish(RunStatus::Succeeded, None, store::now());
                if !save(&run)? {
                    return Ok(());
                }
                tracing::info!(run = %id, seconds = started.elapsed().as_secs_f64(), "training run succeeded");
                if self.settings.activation == ActivationPolicy::Auto {
                    let actor = Actor::system("auto");
                    if let Err(e) = rt.block_on(activation::activate(store, id, &actor)) {
                        tracing::warn!(run = %id, error = %e, "automatic activation refused");
                    }
                }
            }
            Ok(Err(TrainError::Cancelled)) => {
                run.progress.phase = RunPhase::Cancelled;
                run.finish(RunStatus::Cancelled, Some("cancelled".into()), store::now());
                save(&run)?;
            }
            Ok(Err(TrainError::Failed(reason))) => {
                tracing::warn!(run = %id, %reason, "training run failed");
                run.progress.phase = RunPhase::Failed;
                run.finish(RunStatus::Failed, Some(reason), store::now());
                save(&run)?;
            }
            Err(_) => {
                tracing::error!(run = %id, "training run panicked");
                run.progress.phase = RunPhase::Failed;
                run.finish(
                    RunStatus::Failed,
                    Some("internal error in training; see the service log".into()),
                    store::now(),
                );
                save(&run)?;
            }
        }
        Ok(())
    }
}

/// Stops the lease renewal when the run ends, however it ends (a panic included).
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Renews the training lease every third of its length while run `id` executes, and
/// watches for a cancel asked on another replica. Losing the lease stops the run.
async fn renew(
    store: Arc<dyn Store>,
    replica: String,
    ttl: chrono::Duration,
    id: Uuid,
    cancel: Arc<AtomicBool>,
    lost: Arc<AtomicBool>,
) {
    let every = (ttl / 3).to_std().unwrap_or(Duration::from_secs(1));
    let cancel_lease = lease_names::cancel(id);
    // At a steady rate: a slow renewal or cancel check does not push the next one back.
    let mut renewals = tokio::time::interval_at(tokio::time::Instant::now() + every, every);
    renewals.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        renewals.tick().await;
        let now = store::now();
        match store
            .acquire_lease(lease_names::TRAINING, &replica, now, now + ttl)
            .await
        {
            Ok(true) => {}
            Ok(false) => {
                tracing::warn!(run = %id, "training lease lost to another replica; stopping the run");
                lost.store(true, Ordering::SeqCst);
                cancel.store(true, Ordering::SeqCst);
                return;
            }
            // Not fatal yet: the lease lasts three renewals.
            Err(e) => {
                tracing::warn!(run = %id, error = %e.with_causes(), "training lease not renewed")
            }
        }
        if let Ok(Some(asked)) = store.lease(&cancel_lease).await
            && asked.until > now
        {
            tracing::info!(run = %id, by = %asked.holder, "training run cancelled from another replica");
            cancel.store(true, Ordering::SeqCst);
        }
    }
}

/// Every active CP, and the change counter as of reading them.
async fn load_active(store: &dyn Store) -> Result<(Vec<Pattern>, u64), StoreError> {
    // Read the counter first: a change racing the listing is then counted as new next time.
    let latest = store.changes_since(i64::MAX as u64).await?.latest;
    let filter = PatternFilter {
        status: Some(Status::Active),
        ..PatternFilter::default()
    };
    let patterns = store::all_patterns(store, &filter).await?;
    Ok((patterns, latest))
}

/// Moves the calling (training) thread to `SCHED_IDLE`: it runs only when no other thread
/// wants the CPU, so robots' ticks never wait for training. (Nice 19 still left tick p99 at
/// 3.4 ms during a run on 2 cores; idle keeps it at the no-training figure.)
#[cfg(target_os = "linux")]
fn yield_cpu_to_requests() {
    use thread_priority::{
        NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let idle = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
    if let Err(e) = set_thread_priority_and_policy(thread_native_id(), ThreadPriority::Min, idle) {
        tracing::warn!(error = ?e, "training keeps normal CPU priority (could not lower it)");
    }
}

/// Other systems have no `SCHED_IDLE`; training keeps normal priority there.
#[cfg(not(target_os = "linux"))]
fn yield_cpu_to_requests() {}
