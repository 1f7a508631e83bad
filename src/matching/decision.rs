//! Choosing among the CPs that hold: an upper-confidence-bound (UCB1) rule over the
//! reward statistics of the agent's current state. The MATRX agent did this with a
//! Q-table on its own disk and also scored CPs that did not hold; here only CPs that
//! hold are candidates.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use crate::domain::RewardStat;

/// Weight of the exploration term: UCB1's √2.
pub const EXPLORATION: f64 = std::f64::consts::SQRT_2;

/// Who has contributed more to the task so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Contributor {
    Human,
    Robot,
    Equal,
}

/// The agent's small state, the key of the reward statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AgentState {
    /// Progress quartile of the task, 1..=4.
    #[schema(minimum = 1, maximum = 4)]
    pub progress_quartile: u8,
    pub contributed_more: Contributor,
    pub human_standing_still: bool,
}

impl AgentState {
    pub fn validate(&self, field: &str) -> Result<(), crate::domain::ValidationError> {
        if !(1..=4).contains(&self.progress_quartile) {
            return Err(crate::domain::ValidationError::new(
                format!("{field}.progress_quartile"),
                "must be 1..=4",
            ));
        }
        Ok(())
    }

    /// Stable text form, e.g. `q2/human/still`.
    pub fn key(&self) -> String {
        let who = match self.contributed_more {
            Contributor::Human => "human",
            Contributor::Robot => "robot",
            Contributor::Equal => "equal",
        };
        let still = if self.human_standing_still {
            "still"
        } else {
            "moving"
        };
        format!("q{}/{who}/{still}", self.progress_quartile)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct UcbScore {
    pub cp: Uuid,
    /// Rewards reported for this CP in this state.
    pub n: u64,
    pub mean: f64,
    /// `mean + √2·√(ln N / n)` with N the rewards of all candidates in this state;
    /// `null` for an untried CP, which goes first.
    pub ucb: Option<f64>,
}

/// UCB scores of the candidates (CPs that hold), in the order given.
pub fn ucb_scores(candidates: &[Uuid], stats: Option<&HashMap<Uuid, RewardStat>>) -> Vec<UcbScore> {
    let stat = |cp: &Uuid| stats.and_then(|s| s.get(cp)).copied().unwrap_or_default();
    let total: u64 = candidates.iter().map(|cp| stat(cp).n).sum();
    candidates
        .iter()
        .map(|cp| {
            let s = stat(cp);
            let ucb = (s.n > 0)
                .then(|| s.mean() + EXPLORATION * ((total as f64).ln() / s.n as f64).sqrt());
            UcbScore {
                cp: *cp,
                n: s.n,
                mean: s.mean(),
                ucb,
            }
        })
        .collect()
}

/// The candidate to start: the first untried one, else the highest UCB (earlier
/// candidates win ties, so the match ranking breaks them).
pub fn choose(scores: &[UcbScore]) -> Option<Uuid> {
    if let Some(untried) = scores.iter().find(|s| s.ucb.is_none()) {
        return Some(untried.cp);
    }
    let mut best: Option<&UcbScore> = None;
    for score in scores {
        if best.is_none_or(|b| score.ucb > b.ucb) {
            best = Some(score);
        }
    }
    best.map(|s| s.cp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untried_first_then_highest_bound() {
        let (a, b) = (Uuid::new_v4(), Uuid::new_v4());
        let mut stats = HashMap::new();
        stats.insert(a, RewardStat { n: 3, sum: 3.0 });
        let scores = ucb_scores(&[a, b], Some(&stats));
        assert_eq!(choose(&scores), Some(b));
        stats.insert(b, RewardStat { n: 1, sum: 0.0 });
        let scores = ucb_scores(&[a, b], Some(&stats));
        // a: 1 + √2·√(ln4/3) ≈ 1.961; b: 0 + √2·√(ln4) ≈ 1.665
        assert_eq!(choose(&scores), Some(a));
        assert!((scores[0].ucb.unwrap() - (1.0 + (2.0 * 4f64.ln() / 3.0).sqrt())).abs() < 1e-12);
        assert_eq!(choose(&[]), None);
    }

    #[test]
    fn state_keys_are_stable() {
        let s = AgentState {
            progress_quartile: 2,
            contributed_more: Contributor::Human,
            human_standing_still: true,
        };
        assert_eq!(s.key(), "q2/human/still");
        assert!(
            AgentState {
                progress_quartile: 5,
                ..s
            }
            .validate("state")
            .is_err()
        );
    }
}
