//! What the robot learns from rewards: statistics per (state, CP).

use std::collections::HashMap;

use serde::Serialize;
use utoipa::ToSchema;
use uuid::Uuid;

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
