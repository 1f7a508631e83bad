//! What the robot endpoints keep beside the CPs: episodes and their outcomes, the
//! operator's preload pins, reward
//! statistics per (state, CP), and the earlier study's rounds.

use std::collections::HashMap;

use async_trait::async_trait;
use chrono::{DateTime, Utc};
use serde::Serialize;
use utoipa::ToSchema;
use uuid::Uuid;

use super::{AuditEntry, StoreResult};
use crate::domain::Actor;

/// Where an episode's preload came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum PreloadSource {
    /// The active selection of a training run.
    Selection,
    /// The operator's pinned CPs (`PUT /v1/preload`).
    Pin,
    /// The control condition: no memory.
    Control,
    /// Nothing selected or pinned (or all of it disabled).
    None,
}

impl PreloadSource {
    /// The stored spelling, the same as the JSON one.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Selection => "selection",
            Self::Pin => "pin",
            Self::Control => "control",
            Self::None => "none",
        }
    }

    pub fn parse(raw: &str) -> Option<Self> {
        Some(match raw {
            "selection" => Self::Selection,
            "pin" => Self::Pin,
            "control" => Self::Control,
            "none" => Self::None,
            _ => return None,
        })
    }
}

/// How an episode's round ended; imported rounds may miss values (`NA`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, ToSchema)]
pub struct EpisodeOutcome {
    pub time_elapsed: Option<u32>,
    pub remaining_rocks: Option<u32>,
    pub victim_harm: Option<u32>,
    pub success: Option<bool>,
}

#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Episode {
    pub id: Uuid,
    pub participant: String,
    pub round: u32,
    /// Study condition, e.g. `memory`, `control`, or `C1`..`C3` for imported rounds.
    pub condition: Option<String>,
    /// `robot` (opened by a robot) or `import` (an earlier study's round).
    pub source: String,
    /// The CPs handed to the robot at the start.
    pub preload: Vec<Uuid>,
    pub preload_source: PreloadSource,
    /// The selection the preload came from, if any.
    pub selection_id: Option<Uuid>,
    pub created_at: DateTime<Utc>,
    pub outcome: Option<EpisodeOutcome>,
    pub outcome_at: Option<DateTime<Utc>>,
    /// The API key that opened it; only that key (or an operator) reports its rewards
    /// and outcome. `null` for imported rounds.
    pub opened_by: Option<Uuid>,
}

#[derive(Debug, Clone)]
pub struct NewEpisode {
    pub participant: String,
    pub round: u32,
    pub condition: Option<String>,
    pub preload: Vec<Uuid>,
    pub preload_source: PreloadSource,
    pub selection_id: Option<Uuid>,
    /// The key opening it.
    pub opened_by: Uuid,
}

impl NewEpisode {
    /// The episode as both stores record it: a fresh id, opened now by a robot, no outcome.
    pub fn open(self) -> Episode {
        Episode {
            id: Uuid::new_v4(),
            participant: self.participant,
            round: self.round,
            condition: self.condition,
            source: "robot".into(),
            preload: self.preload,
            preload_source: self.preload_source,
            selection_id: self.selection_id,
            created_at: super::now(),
            outcome: None,
            outcome_at: None,
            opened_by: Some(self.opened_by),
        }
    }
}

impl Episode {
    /// The audit entry of its opening. Robots' own writes are audited too: which memory a
    /// participant got matters.
    pub fn opening_audit(&self, actor: &Actor) -> AuditEntry {
        AuditEntry::new(actor, "episode.open", self.id.to_string()).detail(serde_json::json!({
            "participant": self.participant, "round": self.round,
            "condition": self.condition, "preload": self.preload,
        }))
    }
}

/// One round of the earlier study, as read from its CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedRound {
    pub participant: String,
    pub condition: String,
    pub round: u32,
    pub outcome: EpisodeOutcome,
}

#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, ToSchema)]
pub struct RoundImportReport {
    pub created: usize,
    /// Rounds already imported (same participant, condition and round).
    pub already_present: usize,
}

/// Reward statistics of one CP in one state.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, ToSchema)]
pub struct RewardStat {
    pub n: u64,
    pub sum: f64,
}

impl RewardStat {
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            0.0
        } else {
            self.sum / self.n as f64
        }
    }
}

/// All reward statistics: state key → CP → statistics.
pub type RewardTable = HashMap<String, HashMap<Uuid, RewardStat>>;

#[async_trait]
pub trait EpisodeStore: Send + Sync {
    async fn create_episode(&self, new: NewEpisode, actor: &Actor) -> StoreResult<Episode>;

    async fn get_episode(&self, id: Uuid) -> StoreResult<Option<Episode>>;

    /// Records the round's outcome on the episode and on every CP created in it, in
    /// one transaction. `Conflict` when the episode already has one.
    async fn record_outcome(
        &self,
        id: Uuid,
        outcome: crate::domain::Outcome,
        actor: &Actor,
    ) -> StoreResult<Episode>;

    /// The operator's pinned CPs, in order (not filtered by status).
    async fn preload_pins(&self) -> StoreResult<Vec<Uuid>>;

    async fn set_preload_pins(&self, cps: &[Uuid], actor: &Actor) -> StoreResult<()>;

    async fn add_reward(&self, state: &str, cp: Uuid, reward: f64) -> StoreResult<RewardStat>;

    async fn reward_table(&self) -> StoreResult<RewardTable>;

    /// Stores the rounds not stored yet, all in one transaction.
    async fn import_rounds(
        &self,
        rounds: Vec<ImportedRound>,
        actor: &Actor,
    ) -> StoreResult<RoundImportReport>;

    /// Every episode that has an outcome and a condition, for the per-round table.
    async fn finished_episodes(&self) -> StoreResult<Vec<Episode>>;
}
