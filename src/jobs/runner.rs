//! The queue, run on the runtime, and the one thread that trains.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use uuid::Uuid;

use super::activation;
use super::trainer::{TrainError, Trainer, TrainingJob, TrainingOutput};
use crate::config::{ActivationPolicy, TrainingSettings, WhenBusy};
use crate::domain::{
    Actor, Encoder, Pattern, RunOverrides, RunPhase, RunProgress, RunStatus, Status, TrainingRun,
    Trigger, lease_names,
};
use crate::ml::graph::Wiring;
use crate::ml::run::RunReport;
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
    /// The training thread; it takes one job at a time.
    training: mpsc::Sender<Assignment>,
}

#[derive(Default)]
struct QueueState {
    running: Option<Running>,
}

/// What a training thread computes: one run's training, with its inputs owned.
pub(super) struct Assignment {
    run_id: Uuid,
    patterns: Vec<Pattern>,
    epochs: u32,
    seed: u64,
    k: u32,
    runs: u32,
    encoder: Encoder,
    wiring: Wiring,
    /// Written by the trainer, read by the queue task (and `live_progress`).
    progress: Arc<Mutex<RunProgress>>,
    cancel: Arc<AtomicBool>,
    /// The trainer's result, or the panic it raised.
    done: tokio::sync::oneshot::Sender<Trained>,
}

struct Running {
    id: Uuid,
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<RunProgress>>,
}

impl Jobs {
    /// Marks runs an earlier process left unfinished as `interrupted` (at once on a store
    /// only this service uses; on a shared one, once their lease has run out), then starts
    /// the queue and the training thread. Must be called inside the tokio runtime.
    pub async fn start(
        store: Arc<dyn Store>,
        trainer: Arc<dyn Trainer>,
        settings: TrainingSettings,
        replica: String,
    ) -> Result<Self, StoreError> {
        if !store.shared() {
            interrupt_left_over(store.as_ref()).await?;
        }
        // The training thread only computes what it is handed, at idle CPU priority; the
        // queue, the leases and the run records are looked after on the runtime. The thread
        // ends when the queue (the sender's only owner) has gone.
        let (training, assignments) = mpsc::channel::<Assignment>();
        let computing = trainer.clone();
        let preload = settings.preload_encoder.then_some(settings.encoder);
        std::thread::Builder::new()
            .name("cpmem-training".into())
            .spawn(move || {
                yield_cpu_to_requests();
                if let Some(encoder) = preload {
                    computing.prepare(encoder);
                }
                for assignment in assignments {
                    train_one(computing.as_ref(), assignment);
                }
            })
            .expect("the training thread starts");
        let inner = Arc::new(Inner {
            store,
            trainer,
            settings,
            replica,
            state: Mutex::new(QueueState::default()),
            filed: tokio::sync::Notify::new(),
            submit: tokio::sync::Mutex::new(()),
            training,
        });
        tokio::spawn(inner.clone().look_after_the_queue());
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

/// What one look at the queue did.
enum Round {
    Executed,
    /// Nothing queued.
    Idle,
    /// Another process trains (a replica, or `cpmem train`): look again soon.
    Waiting,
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

    async fn look_after_the_queue(self: Arc<Self>) {
        // Only a shared store can get runs from elsewhere, or a replica that died; a store of
        // this process alone needs polling only while a run waits for the lease (held by a
        // `cpmem train`): otherwise its own runs wake the queue.
        let mut poll = POLL;
        loop {
            tokio::select! {
                _ = self.filed.notified() => {}
                _ = tokio::time::sleep(poll) => {}
            }
            // Run every run there is before waiting again.
            let waiting = loop {
                match self.clone().next_round().await {
                    Ok(Round::Executed) => continue,
                    Ok(Round::Idle) => break false,
                    Ok(Round::Waiting) => break true,
                    Err(e) => {
                        tracing::warn!(error = %e.with_causes(), "training queue not read");
                        break true;
                    }
                }
            };
            poll = if waiting || self.store.shared() {
                POLL
            } else {
                Duration::from_secs(3600)
            };
        }
    }

    /// Marks the runs whose replica died `interrupted`, then executes the oldest queued run
    /// if this replica gets the training lease.
    async fn next_round(self: Arc<Self>) -> Result<Round, StoreError> {
        let store = self.store.as_ref();
        let unfinished = store.unfinished_runs().await?;
        if unfinished.is_empty() {
            return Ok(Round::Idle);
        }
        let now = store::now();
        let lease = store.lease(lease_names::TRAINING).await?;
        let mut running_elsewhere = false;
        for run in unfinished.iter().filter(|r| r.status == RunStatus::Running) {
            // This replica is not executing anything now, so a run under its own name is
            // one it lost; another replica's is alive while that replica has the lease.
            let alive = run.replica.as_deref().is_some_and(|replica| {
                replica != self.replica && lease.as_ref().is_some_and(|l| l.held_by(replica, now))
            });
            if alive {
                running_elsewhere = true;
            } else {
                self.interrupt(run).await?;
            }
        }
        let Some(next) = unfinished.iter().find(|r| r.status == RunStatus::Queued) else {
            // A run going on elsewhere is watched, to mark it interrupted if its lease lapses.
            return Ok(if running_elsewhere {
                Round::Waiting
            } else {
                Round::Idle
            });
        };
        let until = now + self.lease_ttl();
        if !store
            .acquire_lease(lease_names::TRAINING, &self.replica, now, until)
            .await?
        {
            return Ok(Round::Waiting); // another replica (or `cpmem train`) trains
        }
        // A task of its own, so a panic in the bookkeeping ends this run, not the queue.
        let id = next.id;
        let executing = self.clone();
        if let Err(e) = tokio::spawn(async move { executing.execute_leased(id).await }).await {
            tracing::error!(run = %id, error = %e, "training run panicked outside training; see the log above");
            self.lock().running = None;
        }
        if let Err(e) = store
            .release_lease(lease_names::TRAINING, &self.replica)
            .await
        {
            tracing::warn!(error = %e.with_causes(), "training lease not released; it runs out by itself");
        }
        Ok(Round::Executed)
    }

    async fn interrupt(&self, run: &TrainingRun) -> Result<(), StoreError> {
        let mut dead = run.clone();
        dead.interrupt(store::now());
        if self.store.save_run_if(&dead, RunStatus::Running).await? {
            tracing::warn!(run = %run.id, replica = ?run.replica, "training run marked interrupted: its replica stopped renewing its lease");
        }
        Ok(())
    }

    /// Executes run `id` while holding the training lease, renewing it on the side.
    async fn execute_leased(&self, id: Uuid) -> Result<(), StoreError> {
        let cancel = Arc::new(AtomicBool::new(false));
        let lost = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(Mutex::new(RunProgress::default()));
        self.lock().running = Some(Running {
            id,
            cancel: cancel.clone(),
            progress: progress.clone(),
        });
        let _renewer = AbortOnDrop(tokio::spawn(renew(
            self.store.clone(),
            self.replica.clone(),
            self.lease_ttl(),
            id,
            cancel.clone(),
            lost.clone(),
        )));
        let executed = self.execute(id, &cancel, &lost, &progress).await;
        self.lock().running = None;
        if let Err(e) = &executed {
            tracing::error!(run = %id, error = %e.with_causes(), "training run could not be recorded");
        }
        executed
    }

    async fn execute(
        &self,
        id: Uuid,
        cancel: &Arc<AtomicBool>,
        lost: &AtomicBool,
        live: &Arc<Mutex<RunProgress>>,
    ) -> Result<(), StoreError> {
        let store = self.store.as_ref();
        let mut run = store.get_run(id).await?;
        let started = Instant::now();
        run.start(&self.replica, store::now());
        *live.lock().expect("progress lock") = run.progress.clone();
        if !store.save_run_if(&run, RunStatus::Queued).await? {
            return Ok(()); // cancelled since it was listed
        }
        let training = self.training.clone();
        let dispatch = move |assignment| {
            training
                .send(assignment)
                .expect("the training thread lives as long as the queue");
        };
        train_to_the_end(
            store,
            &self.settings,
            run,
            started,
            dispatch,
            Wiring::default(),
            cancel,
            lost,
            live,
        )
        .await
        .map(|_| ())
    }
}

/// Runs `run` (saved as running, by this executor) from reading its CPs to its recorded end:
/// `dispatch` hands the training to a thread; meanwhile the progress in `live` is saved at
/// most once per [`PERSIST_EVERY`]. A save refused because another replica marked the run
/// interrupted sets `lost` and `cancel`.
#[allow(clippy::too_many_arguments)]
pub(super) async fn train_to_the_end(
    store: &dyn Store,
    settings: &TrainingSettings,
    mut run: TrainingRun,
    started: Instant,
    dispatch: impl FnOnce(Assignment),
    wiring: Wiring,
    cancel: &Arc<AtomicBool>,
    lost: &AtomicBool,
    live: &Arc<Mutex<RunProgress>>,
) -> Result<Option<RunReport>, StoreError> {
    let (patterns, change_seq) = load_active(store).await?;
    run.change_seq = Some(change_seq);
    run.cps = Some(patterns.len() as u32);
    run.timings.insert(
        "load_seconds".into(),
        started.elapsed().as_secs_f64().into(),
    );

    let (done, trained) = tokio::sync::oneshot::channel();
    dispatch(Assignment {
        run_id: run.id,
        patterns,
        epochs: run.overrides.epochs.unwrap_or(settings.epochs),
        seed: run.overrides.seed.unwrap_or(settings.seed),
        k: run.overrides.k.unwrap_or(settings.k),
        runs: run.overrides.runs.unwrap_or(settings.runs),
        encoder: run.overrides.encoder.unwrap_or(settings.encoder),
        wiring,
        progress: live.clone(),
        cancel: cancel.clone(),
        done,
    });
    let mut persist =
        tokio::time::interval_at(tokio::time::Instant::now() + PERSIST_EVERY, PERSIST_EVERY);
    persist.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tokio::pin!(trained);
    let trained = loop {
        tokio::select! {
            trained = &mut trained => break trained,
            _ = persist.tick() => {
                let mut snapshot = run.clone();
                snapshot.progress = live.lock().expect("progress lock").clone();
                match store.save_run_if(&snapshot, RunStatus::Running).await {
                    Ok(true) => {}
                    Ok(false) => {
                        tracing::warn!(run = %run.id, "training run was marked interrupted by another replica; this replica's result is dropped");
                        lost.store(true, Ordering::SeqCst);
                        cancel.store(true, Ordering::SeqCst);
                    }
                    Err(e) => {
                        tracing::warn!(run = %run.id, error = %e.with_causes(), "progress not saved")
                    }
                }
            }
        }
    };
    run.progress = live.lock().expect("progress lock").clone();
    record_outcome(
        store,
        settings,
        run,
        started,
        lost.load(Ordering::SeqCst),
        // A closed channel means the training thread died mid-run: a panic all the same.
        trained.unwrap_or_else(|_| Err(Box::new("the training thread ended"))),
    )
    .await
}

/// What a run's training gave: its result, its failure, or the panic it raised.
pub(super) type Trained = std::thread::Result<Result<TrainingOutput, TrainError>>;

/// Records how run `run` (status running) ended, and activates its selection when
/// `activation = "auto"`; gives back the report of a run recorded as succeeded. Each write holds only while the run is still running: a replica
/// that found its lease run out may have marked it interrupted meanwhile, and then this
/// result is dropped. `lost` says this executor already knows it lost the lease.
pub(super) async fn record_outcome(
    store: &dyn Store,
    settings: &TrainingSettings,
    mut run: TrainingRun,
    started: Instant,
    lost: bool,
    trained: Trained,
) -> Result<Option<RunReport>, StoreError> {
    let id = run.id;
    run.timings.insert(
        "total_seconds".into(),
        started.elapsed().as_secs_f64().into(),
    );
    if lost {
        // Whoever noticed marks it interrupted; mark it so here if nobody has yet.
        run.interrupt(store::now());
        store.save_run_if(&run, RunStatus::Running).await?;
        return Ok(None);
    }
    let save = |run: TrainingRun| async move {
        let saved = store.save_run_if(&run, RunStatus::Running).await?;
        if !saved {
            tracing::warn!(run = %id, "training run was marked interrupted by another replica; this replica's result is dropped");
        }
        Ok::<_, StoreError>(saved)
    };
    match trained {
        Ok(Ok(output)) => {
            for (name, svg) in &output.plots {
                store.save_plot(id, name, svg).await?;
            }
            for (phase, seconds) in output.timings {
                run.timings.insert(phase, seconds.into());
            }
            let report = output.report;
            run.result = match serde_json::to_value(&report) {
                Ok(document) => Some(document),
                Err(e) => {
                    run.progress.phase = RunPhase::Failed;
                    run.finish(
                        RunStatus::Failed,
                        Some(format!("the run's report did not serialize: {e}")),
                        store::now(),
                    );
                    save(run).await?;
                    return Ok(None);
                }
            };
            run.selected_cps = output.selected_cps;
            run.embeddings = output.embeddings;
            run.progress.phase = RunPhase::Done;
            run.finish(RunStatus::Succeeded, None, store::now());
            if !save(run).await? {
                return Ok(None);
            }
            tracing::info!(run = %id, seconds = started.elapsed().as_secs_f64(), "training run succeeded");
            if settings.activation == ActivationPolicy::Auto {
                let actor = Actor::system("auto");
                if let Err(e) = activation::activate(store, id, &actor).await {
                    tracing::warn!(run = %id, error = %e, "automatic activation refused");
                }
            }
            return Ok(Some(report));
        }
        Ok(Err(TrainError::Cancelled)) => {
            run.progress.phase = RunPhase::Cancelled;
            run.finish(RunStatus::Cancelled, Some("cancelled".into()), store::now());
            save(run).await?;
        }
        Ok(Err(TrainError::Failed(reason))) => {
            tracing::warn!(run = %id, %reason, "training run failed");
            run.progress.phase = RunPhase::Failed;
            run.finish(RunStatus::Failed, Some(reason), store::now());
            save(run).await?;
        }
        Err(_) => {
            tracing::error!(run = %id, "training run panicked");
            run.progress.phase = RunPhase::Failed;
            run.finish(
                RunStatus::Failed,
                Some("internal error in training; see the service log".into()),
                store::now(),
            );
            save(run).await?;
        }
    }
    Ok(None)
}

/// On a store only this service uses, every unfinished run at start was left by an earlier
/// process of it, except a `cpmem train` run whose process holds the training lease now:
/// one running beside the service. (A service's own lease outlives its crash, so only
/// `trigger: cli` runs are asked about theirs.)
async fn interrupt_left_over(store: &dyn Store) -> Result<(), StoreError> {
    let now = store::now();
    let lease = store.lease(lease_names::TRAINING).await?;
    let mut interrupted = 0;
    for run in store.unfinished_runs().await? {
        let alive = run.status == RunStatus::Running
            && run.trigger == Trigger::Cli
            && run
                .replica
                .as_deref()
                .is_some_and(|replica| lease.as_ref().is_some_and(|l| l.held_by(replica, now)));
        if alive {
            continue;
        }
        let mut dead = run.clone();
        dead.interrupt(now);
        if store.save_run_if(&dead, run.status).await? {
            interrupted += 1;
        }
    }
    if interrupted > 0 {
        tracing::warn!(
            interrupted,
            "training runs of an earlier process marked failed (interrupted)"
        );
    }
    Ok(())
}

/// Runs one assignment's training on the calling (training) thread and sends back its
/// result; a panic is caught and sent back too, so the thread lives on.
pub(super) fn train_one(trainer: &dyn Trainer, assignment: Assignment) {
    let Assignment {
        run_id,
        patterns,
        epochs,
        seed,
        k,
        runs,
        encoder,
        wiring,
        progress,
        cancel,
        done,
    } = assignment;
    let report = move |p: RunProgress| *progress.lock().expect("progress lock") = p;
    let job = TrainingJob {
        run_id,
        patterns: &patterns,
        epochs,
        seed,
        k,
        runs,
        encoder,
        wiring,
        progress: &report,
        cancel: &cancel,
    };
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| trainer.train(job)));
    // Nobody waits any more when the queue task has gone; the result has nowhere to go.
    let _ = done.send(outcome);
}

/// Stops the lease renewal when the run ends, however it ends (a panic included).
pub(super) struct AbortOnDrop(pub(super) tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Renews the training lease every third of its length while run `id` executes, and
/// watches for a cancel asked on another replica. Losing the lease stops the run.
pub(super) async fn renew(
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
pub(super) async fn load_active(store: &dyn Store) -> Result<(Vec<Pattern>, u64), StoreError> {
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
