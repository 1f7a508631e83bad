//! Training runs, their plots, and which run's selection is active.

use async_trait::async_trait;
use uuid::Uuid;

use super::{Page, PageRequest, StoreResult};
use crate::domain::{Activation, Actor, RunStatus, TrainingRun};

#[async_trait]
pub trait RunStore: Send + Sync {
    /// Records a new (queued) run; audited as `run.request`.
    async fn create_run(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()>;

    /// Replaces a run's document (progress, status, result).
    async fn save_run(&self, run: &TrainingRun) -> StoreResult<()>;

    /// [`RunStore::save_run`] only while the stored run's status is still `expected`, in
    /// one transaction; false (and nothing written) when it is not. Replicas race for a
    /// run's fate with it: the one that marks it `interrupted` against the one finishing it.
    async fn save_run_if(&self, run: &TrainingRun, expected: RunStatus) -> StoreResult<bool>;

    async fn get_run(&self, id: Uuid) -> StoreResult<TrainingRun>;

    /// The queued and running runs, oldest first.
    async fn unfinished_runs(&self) -> StoreResult<Vec<TrainingRun>>;

    /// Newest first.
    async fn list_runs(&self, page: PageRequest) -> StoreResult<Page<TrainingRun>>;

    /// The newest succeeded run, if any.
    async fn latest_succeeded_run(&self) -> StoreResult<Option<TrainingRun>>;

    async fn save_plot(&self, run: Uuid, name: &str, svg: &str) -> StoreResult<()>;

    async fn get_plot(&self, run: Uuid, name: &str) -> StoreResult<String>;

    /// Makes `activation` the active selection (the previous one joins the history) and
    /// stores `run` (with its review) in the same transaction; audited as `selection.activate`.
    async fn activate(
        &self,
        activation: &Activation,
        run: &TrainingRun,
        actor: &Actor,
    ) -> StoreResult<()>;

    /// Saves a rejected run with its review; audited as `run.reject`.
    async fn reject(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()>;

    async fn active_activation(&self) -> StoreResult<Option<Activation>>;

    /// Every activation, newest first.
    async fn activation_history(&self) -> StoreResult<Vec<Activation>>;
}
