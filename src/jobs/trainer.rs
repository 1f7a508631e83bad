//! The boundary between the job machinery and the learning code.

use std::sync::atomic::AtomicBool;

use uuid::Uuid;

use crate::domain::{CpEmbedding, Encoder, Pattern, RunProgress};
use crate::ml::graph::Wiring;
use crate::ml::run::RunReport;

/// What one run trains on and how it reports back.
pub struct TrainingJob<'a> {
    /// The `TrainingRun` this is; its artifacts are kept under this id.
    pub run_id: Uuid,
    pub patterns: &'a [Pattern],
    /// The run's overrides, defaults already filled in from the settings.
    pub epochs: u32,
    pub seed: u64,
    pub k: u32,
    /// Seeds the consensus selection trains.
    pub runs: u32,
    pub encoder: Encoder,
    /// How node text feeds the graph; the service always uses the default, `cpmem train
    /// --wiring notebook` the published notebook's.
    pub wiring: Wiring,
    /// Called often (every few epochs); cheap.
    pub progress: &'a (dyn Fn(RunProgress) + Sync),
    /// Set when the run is cancelled; the trainer stops soon after and returns `Cancelled`.
    pub cancel: &'a AtomicBool,
}

pub struct TrainingOutput {
    /// The run's document, as the API and `cpmem train --json` show it.
    pub report: RunReport,
    pub selected_cps: Vec<Uuid>,
    pub embeddings: Vec<CpEmbedding>,
    /// `(file name, SVG text)`, e.g. `loss.svg`, `clusters.svg`.
    pub plots: Vec<(String, String)>,
    /// Phase timings in seconds.
    pub timings: Vec<(String, f64)>,
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("cancelled")]
    Cancelled,
    /// A problem a user can act on (no model, too few CPs, ...).
    #[error("{0}")]
    Failed(String),
}

/// Trains, clusters and selects; synchronous, run on the jobs thread.
pub trait Trainer: Send + Sync {
    /// Whether training can run at all (e.g. the encoder model's files are in place); the
    /// message says how to fix it. Checked, cheaply, before a run with `encoder` is accepted.
    fn check(&self, _encoder: Encoder) -> Result<(), String> {
        Ok(())
    }

    /// Readies what a run with `encoder` needs (the RGCN trainer loads the encoder), so the
    /// first run does not wait for it. Called on the training thread before its first run; a
    /// failure is the run's to report, when it tries again.
    fn prepare(&self, _encoder: Encoder) {}

    fn train(&self, job: TrainingJob<'_>) -> Result<TrainingOutput, TrainError>;
}
