//! Training runs, their plots, and which run's selection is active.

use async_trait::async_trait;
use uuid::Uuid;

use super::{Page, PageRequest, StoreResult};
use crate::domain::{Activation, Actor, TrainingRun};

#[async_trait]
pub trait RunStore: Send + Sync {
    /// Records a new (queued) run; audited as `run.request`.
    async fn create_run(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()>;

    /// Replaces a run's document (progress, status, result).
    async fn save_run(&self, run: &TrainingRun) -> StoreResult<()>;

    async fn get_run(&self, id: Uuid) -> StoreResult<TrainingRun>;

    /// Newest first.
    async fn list_runs(&self, page: PageRequest) -> StoreResult<Page<TrainingRun>>;

    /// The newest succeeded run, if any.
    async fn latest_succeeded_run(&self) -> StoreResult<Option<TrainingRun>>;

    /// Marks every queued or running run failed with reason `interrupted`: on start, no
    /// run of an earlier process can still be going. Returns how many.
    async fn interrupt_unfinished(&self) -> StoreResult<u64>;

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
