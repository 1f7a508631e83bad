//! What a training run is: its request, its life (queued → running → succeeded, failed or
//! cancelled), its progress, and what it found.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::ValidationError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl RunStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Queued => "queued",
            Self::Running => "running",
            Self::Succeeded => "succeeded",
            Self::Failed => "failed",
            Self::Cancelled => "cancelled",
        }
    }

    pub fn is_finished(self) -> bool {
        matches!(self, Self::Succeeded | Self::Failed | Self::Cancelled)
    }
}

/// The plots a succeeded run keeps: loss and accuracy per epoch, and the clusters.
pub const RUN_PLOTS: [&str; 2] = ["loss.svg", "clusters.svg"];

/// Who asked for the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    Manual,
    Schedule,
    Cli,
}

/// The sentence encoder that turns node text into the RGCN's input features.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Encoder {
    /// `all-MiniLM-L6-v2`, 384-d: fast, and what cpmem uses unless told otherwise.
    #[default]
    Minilm,
    /// `all-mpnet-base-v2`, 768-d: the paper's own encoder.
    Mpnet,
}

impl Encoder {
    pub const ALL: [Self; 2] = [Self::Minilm, Self::Mpnet];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Minilm => "minilm",
            Self::Mpnet => "mpnet",
        }
    }

    pub fn parse(raw: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.as_str() == raw)
    }
}

/// The paper's recipe, as a run follows it unless the settings (`training.*`) or the request
/// say otherwise; spelled here once for the service, the CLI and the learning code.
pub mod recipe {
    pub const EPOCHS: u32 = 2000;
    pub const SEED: u64 = 0;
    /// Clusters of the graph embeddings.
    pub const K: u32 = 5;
    /// Seeded trainings whose picks make the consensus (1 = the paper's single-run rule).
    pub const RUNS: u32 = 5;
    /// Adam's learning rate.
    pub const LEARNING_RATE: f32 = 1e-3;
}

/// What a request may change about the recipe; the rest is the recipe's (ARCHITECTURE.md, "Learning").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RunOverrides {
    /// Epochs per training, 1..=100000 (default 2000).
    #[schema(minimum = 1, maximum = 100000)]
    pub epochs: Option<u32>,
    /// Base seed (default 0); the consensus runs derive theirs from it.
    #[schema(minimum = 0, maximum = 9223372036854775807_i64)]
    pub seed: Option<u64>,
    /// Clusters, 2..=50 (default 5).
    #[schema(minimum = 2, maximum = 50)]
    pub k: Option<u32>,
    /// Seeded trainings whose picks make the consensus, 1..=20 (default 5).
    #[schema(minimum = 1, maximum = 20)]
    pub runs: Option<u32>,
    /// Sentence encoder (default the `training.encoder` setting, `minilm`).
    pub encoder: Option<Encoder>,
}

impl RunOverrides {
    pub const MAX_EPOCHS: u32 = 100_000;
    pub const MAX_K: u32 = 50;
    pub const MAX_RUNS: u32 = 20;

    pub fn validated(self) -> Result<Self, ValidationError> {
        if let Some(epochs) = self.epochs
            && !(1..=Self::MAX_EPOCHS).contains(&epochs)
        {
            return Err(ValidationError::new(
                "epochs",
                format!("between 1 and {}", Self::MAX_EPOCHS),
            ));
        }
        if self.seed.is_some_and(|seed| seed > i64::MAX as u64) {
            // Stores and JSON clients hold a 64-bit signed integer.
            return Err(ValidationError::new(
                "seed",
                format!("between 0 and {}", i64::MAX),
            ));
        }
        if let Some(k) = self.k
            && !(2..=Self::MAX_K).contains(&k)
        {
            return Err(ValidationError::new(
                "k",
                format!("between 2 and {}", Self::MAX_K),
            ));
        }
        if let Some(runs) = self.runs
            && !(1..=Self::MAX_RUNS).contains(&runs)
        {
            return Err(ValidationError::new(
                "runs",
                format!("between 1 and {}", Self::MAX_RUNS),
            ));
        }
        Ok(self)
    }
}

/// The step a run is at. A finished run ends at `done`, `failed` or `cancelled`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RunPhase {
    #[default]
    Queued,
    /// Reading the CPs it trains on.
    Loading,
    /// Building the graphs and encoding their sentences.
    Embedding,
    Training,
    /// Clustering the embeddings and picking the CP.
    Selecting,
    Done,
    Failed,
    Cancelled,
}

/// Where a run is; updated as it goes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RunProgress {
    pub phase: RunPhase,
    /// Which of the consensus trainings is running (from 1).
    pub training: u32,
    pub trainings: u32,
    pub epoch: u32,
    pub epochs: u32,
    pub loss: Option<f32>,
    pub accuracy: Option<f32>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ReviewDecision {
    Activated,
    Rejected,
}

/// An operator's verdict on a succeeded run's selection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Review {
    pub decision: ReviewDecision,
    pub by: String,
    pub at: DateTime<Utc>,
    pub reason: Option<String>,
}

/// One CP's place in a run's embedding space, for "similar CPs".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CpEmbedding {
    pub cp: Uuid,
    pub cluster: u32,
    pub vector: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TrainingRun {
    pub id: Uuid,
    pub status: RunStatus,
    pub trigger: Trigger,
    pub requested_by: String,
    pub overrides: RunOverrides,
    pub progress: RunProgress,
    pub created_at: DateTime<Utc>,
    pub started_at: Option<DateTime<Utc>>,
    pub finished_at: Option<DateTime<Utc>>,
    /// Why a run failed or was cancelled (`interrupted` after a crash or restart).
    pub reason: Option<String>,
    /// The store's change counter when the run read its CPs (`min_new_cps` counts from it).
    pub change_seq: Option<u64>,
    /// How many active CPs it trained on.
    pub cps: Option<u32>,
    /// Phase timings in seconds: `total_seconds`; when succeeded `prepare_seconds` (the
    /// graphs and their sentence vectors) and `train_seconds_per_training`; and
    /// `encoder_load_seconds` only if the run itself loaded the encoder (the service loads
    /// the configured one at start unless `training.preload_encoder` is false).
    #[schema(value_type = Object)]
    pub timings: serde_json::Map<String, serde_json::Value>,
    /// When succeeded: the same document as `cpmem train --json` (clusters, per-seed picks,
    /// `selected`, ...).
    #[schema(value_type = Option<Object>)]
    pub result: Option<serde_json::Value>,
    /// The CP(s) it selected.
    pub selected_cps: Vec<Uuid>,
    /// Per-CP graph embeddings of its first training, for `GET /v1/cps/{id}/similar`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    #[schema(ignore)]
    pub embeddings: Vec<CpEmbedding>,
    pub review: Option<Review>,
    /// The replica that executes (or executed) it: the `replica_id` of that cpmem process.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replica: Option<String>,
}

impl TrainingRun {
    pub fn queued(
        trigger: Trigger,
        requested_by: &str,
        overrides: RunOverrides,
        at: DateTime<Utc>,
    ) -> Self {
        Self {
            id: Uuid::new_v4(),
            status: RunStatus::Queued,
            trigger,
            requested_by: requested_by.to_owned(),
            overrides,
            progress: RunProgress::default(),
            created_at: at,
            started_at: None,
            finished_at: None,
            reason: None,
            change_seq: None,
            cps: None,
            timings: serde_json::Map::new(),
            result: None,
            selected_cps: Vec::new(),
            embeddings: Vec::new(),
            review: None,
            replica: None,
        }
    }

    pub fn finish(&mut self, status: RunStatus, reason: Option<String>, at: DateTime<Utc>) {
        self.status = status;
        self.reason = reason;
        self.finished_at = Some(at);
    }

    /// Running on `replica` from `at`, reading its CPs first.
    pub fn start(&mut self, replica: &str, at: DateTime<Utc>) {
        self.status = RunStatus::Running;
        self.started_at = Some(at);
        self.replica = Some(replica.to_owned());
        self.progress = RunProgress {
            phase: RunPhase::Loading,
            ..RunProgress::default()
        };
    }

    /// Failed with reason `interrupted`: its executor died or lost its lease.
    pub fn interrupt(&mut self, at: DateTime<Utc>) {
        self.finish(RunStatus::Failed, Some("interrupted".into()), at);
        self.progress.phase = RunPhase::Failed;
    }
}

/// The selection robots get: which run it came from and who made it active.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Activation {
    pub id: Uuid,
    pub run_id: Uuid,
    pub cps: Vec<Uuid>,
    /// `auto` or the operator who approved it.
    pub activated_by: String,
    pub activated_at: DateTime<Utc>,
    /// When a later activation replaced it (history entries only).
    pub deactivated_at: Option<DateTime<Utc>>,
    /// The run's `selected` document (cluster, rule, ...).
    #[schema(value_type = Option<Object>)]
    pub selected: Option<serde_json::Value>,
}
