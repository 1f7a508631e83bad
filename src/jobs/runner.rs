//! The queue and its one worker thread.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use tokio::runtime::Handle;
use uuid::Uuid;

use super::activation;
use super::trainer::{TrainError, Trainer, TrainingJob};
use crate::config::{ActivationPolicy, TrainingSettings, WhenBusy};
use crate::domain::{
    Actor, Pattern, RunOverrides, RunProgress, RunStatus, Status, TrainingRun, Trigger,
};
use crate::store::{self, PageRequest, PatternFilter, Store, StoreError, page::MAX_PAGE};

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
    state: Mutex<QueueState>,
    wake: Condvar,
    /// Serialises submissions so the busy check and the insert are one step.
    submit: tokio::sync::Mutex<()>,
    runtime: Handle,
}

#[derive(Default)]
struct QueueState {
    queued: VecDeque<Uuid>,
    running: Option<Running>,
}

struct Running {
    id: Uuid,
    cancel: Arc<AtomicBool>,
    progress: Arc<Mutex<RunProgress>>,
}

impl Jobs {
    /// Marks runs an earlier process left unfinished as `interrupted`, then starts the
    /// worker thread. Must be called inside the tokio runtime.
    pub async fn start(
        store: Arc<dyn Store>,
        trainer: Arc<dyn Trainer>,
        settings: TrainingSettings,
    ) -> Result<Self, StoreError> {
        let interrupted = store.interrupt_unfinished().await?;
        if interrupted > 0 {
            tracing::warn!(
                interrupted,
                "training runs of an earlier process marked failed (interrupted)"
            );
        }
        let inner = Arc::new(Inner {
            store,
            trainer,
            settings,
            state: Mutex::new(QueueState::default()),
            wake: Condvar::new(),
            submit: tokio::sync::Mutex::new(()),
            runtime: Handle::current(),
        });
        let worker = inner.clone();
        std::thread::Builder::new()
            .name("cpmem-training".into())
            .spawn(move || {
                yield_cpu_to_requests();
                worker.work()
            })
            .expect("the training thread starts");
        Ok(Self { inner })
    }

    pub fn store(&self) -> &Arc<dyn Store> {
        &self.inner.store
    }

    pub fn settings(&self) -> &TrainingSettings {
        &self.inner.settings
    }

    /// Whether runs can train here; the message says what to fix.
    pub fn ready(&self) -> Result<(), String> {
        self.inner.trainer.check()
    }

    /// Files a run; it starts when the ones before it are done.
    pub async fn submit(
        &self,
        trigger: Trigger,
        overrides: RunOverrides,
        actor: &Actor,
    ) -> Result<TrainingRun, SubmitError> {
        let _serial = self.inner.submit.lock().await;
        if self.inner.settings.when_busy == WhenBusy::Reject
            && let Some(busy) = self.busy_with()
        {
            return Err(SubmitError::Busy(busy));
        }
        let run = TrainingRun::queued(trigger, &actor.name, overrides, store::now());
        self.inner.store.create_run(&run, actor).await?;
        self.inner.lock().queued.push_back(run.id);
        self.inner.wake.notify_one();
        tracing::info!(run = %run.id, ?trigger, "training run queued");
        Ok(run)
    }

    /// The run this process is running or will run next, if any.
    pub fn busy_with(&self) -> Option<Uuid> {
        let state = self.inner.lock();
        state
            .running
            .as_ref()
            .map(|r| r.id)
            .or_else(|| state.queued.front().copied())
    }

    /// Progress of the run this process is running, fresher than the stored one.
    pub fn live_progress(&self, id: Uuid) -> Option<RunProgress> {
        let state = self.inner.lock();
        let running = state.running.as_ref().filter(|r| r.id == id)?;
        let progress = running.progress.lock().expect("progress lock").clone();
        Some(progress)
    }

    /// Cancels a queued run at once, or asks the running one to stop (it stops within an
    /// epoch). Returns the run as it is now.
    pub async fn cancel(&self, id: Uuid, actor: &Actor) -> Result<TrainingRun, StoreError> {
        let mut run = self.inner.store.get_run(id).await?;
        if run.status.is_finished() {
            return Err(StoreError::Conflict(format!(
                "run {id} has already {}",
                run.status.as_str()
            )));
        }
        let was_queued = {
            let mut state = self.inner.lock();
            if let Some(running) = state.running.as_ref().filter(|r| r.id == id) {
                running.cancel.store(true, Ordering::SeqCst);
                false
            } else {
                state.queued.retain(|queued| *queued != id);
                true
            }
        };
        if was_queued {
            run.finish(
                RunStatus::Cancelled,
                Some(format!("cancelled by {}", actor.name)),
                store::now(),
            );
            run.progress.phase = "cancelled".into();
            self.inner.store.save_run(&run).await?;
        }
        tracing::info!(run = %id, by = %actor.name, "training run cancelled");
        Ok(run)
    }
}

impl Inner {
    fn lock(&self) -> std::sync::MutexGuard<'_, QueueState> {
        self.state.lock().expect("queue lock")
    }

    fn work(self: Arc<Self>) {
        loop {
            let (id, cancel, progress) = {
                let mut state = self.lock();
                let id = loop {
                    if let Some(id) = state.queued.pop_front() {
                        break id;
                    }
                    state = self.wake.wait(state).expect("queue lock");
                };
                let cancel = Arc::new(AtomicBool::new(false));
                let progress = Arc::new(Mutex::new(RunProgress::default()));
                state.running = Some(Running {
                    id,
                    cancel: cancel.clone(),
                    progress: progress.clone(),
                });
                (id, cancel, progress)
            };
            if let Err(e) = self.execute(id, &cancel, &progress) {
                tracing::error!(run = %id, error = %e.with_causes(), "training run could not be recorded");
            }
            self.lock().running = None;
        }
    }

    fn execute(
        &self,
        id: Uuid,
        cancel: &AtomicBool,
        live: &Mutex<RunProgress>,
    ) -> Result<(), StoreError> {
        let store = self.store.as_ref();
        let rt = &self.runtime;
        let mut run = rt.block_on(store.get_run(id))?;
        let started = Instant::now();
        run.status = RunStatus::Running;
        run.started_at = Some(crate::store::now());
        run.progress = RunProgress {
            phase: "loading".into(),
            ..RunProgress::default()
        };
        *live.lock().expect("progress lock") = run.progress.clone();
        rt.block_on(store.save_run(&run))?;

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
                if let Err(e) = self.runtime.block_on(store.save_run(&guard.1)) {
                    tracing::warn!(run = %id, error = %e.with_causes(), "progress not saved");
                }
            }
        };
        let defaults = &self.settings;
        let job = TrainingJob {
            patterns: &patterns,
            epochs: run.overrides.epochs.unwrap_or(defaults.epochs),
            seed: run.overrides.seed.unwrap_or(defaults.seed),
            k: run.overrides.k.unwrap_or(defaults.k),
            runs: defaults.runs,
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
                run.progress.phase = "done".into();
                run.finish(RunStatus::Succeeded, None, store::now());
                rt.block_on(store.save_run(&run))?;
                tracing::info!(run = %id, seconds = started.elapsed().as_secs_f64(), "training run succeeded");
                if self.settings.activation == ActivationPolicy::Auto {
                    let actor = Actor::system("auto");
                    if let Err(e) = rt.block_on(activation::activate(store, id, &actor)) {
                        tracing::warn!(run = %id, error = %e, "automatic activation refused");
                    }
                }
            }
            Ok(Err(TrainError::Cancelled)) => {
                run.progress.phase = "cancelled".into();
                run.finish(RunStatus::Cancelled, Some("cancelled".into()), store::now());
                rt.block_on(store.save_run(&run))?;
            }
            Ok(Err(TrainError::Failed(reason))) => {
                tracing::warn!(run = %id, %reason, "training run failed");
                run.progress.phase = "failed".into();
                run.finish(RunStatus::Failed, Some(reason), store::now());
                rt.block_on(store.save_run(&run))?;
            }
            Err(_) => {
                tracing::error!(run = %id, "training run panicked");
                run.progress.phase = "failed".into();
                run.finish(
                    RunStatus::Failed,
                    Some("internal error in training; see the service log".into()),
                    store::now(),
                );
                rt.block_on(store.save_run(&run))?;
            }
        }
        Ok(())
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
    let mut page = PageRequest::first(MAX_PAGE);
    let mut patterns = Vec::new();
    loop {
        let batch = store.list_patterns(&filter, page.clone()).await?;
        patterns.extend(batch.items);
        match batch.next_cursor {
            Some(cursor) => {
                page.after = Some(
                    crate::store::Cursor::decode(&cursor)
                        .map_err(|e| StoreError::caused("a listing's cursor", e))?,
                )
            }
            None => break,
        }
    }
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
