//! What the robot endpoints keep beside the CPs: episodes and their outcomes, the
//! operator's preload pins, reward
//! statistics per (state, CP), and the earlier study's rounds.

use async_trait::async_trait;
use serde::Serialize;
use utoipa::ToSchema;
use uuid::Uuid;

use super::StoreResult;
use crate::domain::{Actor, Episode, EpisodeOutcome, NewEpisode, RewardStat, RewardTable};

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
