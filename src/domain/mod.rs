//! The domain of collaboration patterns (CPs): value types, their validation and the
//! three input shapes (the service's own model, the study's box format and the MATRX
//! editor's message).
//! No I/O happens here.

mod audit;
mod cp_ref;
mod editor;
mod episode;
mod input;
mod key;
mod lease;
mod pattern;
mod reward;
mod role;
mod study;
mod text;
mod training;

pub use audit::{AuditAction, AuditEntry};
pub use cp_ref::CpRef;
pub use editor::EditorMessage;
pub use episode::{Episode, EpisodeOutcome, NewEpisode, PreloadSource};
pub use input::{
    PatternInput, PatternInputShape, PatternPatch, field_error, from_json_value, parse_pattern_json,
};
pub use key::ApiKey;
pub use lease::{Lease, lease_names};
pub use pattern::{
    Action, Condition, MAX_CONDITIONS, MAX_INTEGER, MAX_OUTCOME_VALUE, MAX_STEPS, Outcome, Pattern,
    PatternContent, Status, Step, check_integer,
};
pub use reward::{RewardStat, RewardTable};
pub use role::{Actor, Role};
pub use study::{StudyItem, StudyItemKind, StudyPattern, boxes_to_conditions};
pub use text::{MAX_TEXT_CHARS, TERM_PATTERN, TEXT_PATTERN, Term, Text, normalize};
pub use training::{
    Activation, CpEmbedding, Encoder, RUN_PLOTS, Review, ReviewDecision, RunOverrides, RunPhase,
    RunProgress, RunStatus, TrainingRun, Trigger, recipe,
};

/// A client's mistake in a CP, with the JSON path of the offending field.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ValidationError {
    pub field: String,
    pub reason: String,
}

impl ValidationError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}
