//! An episode: one round of a participant with a robot, what the robot was handed at the
//! start, and how the round ended.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

/// Where an episode's preload came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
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
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EpisodeOutcome {
    pub time_elapsed: Option<u32>,
    pub remaining_rocks: Option<u32>,
    pub victim_harm: Option<u32>,
    pub success: Option<bool>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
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
    /// The episode as both stores record it: a fresh id, opened `at` by a robot, no outcome.
    pub fn open(self, at: DateTime<Utc>) -> Episode {
        Episode {
            id: Uuid::new_v4(),
            participant: self.participant,
            round: self.round,
            condition: self.condition,
            source: "robot".into(),
            preload: self.preload,
            preload_source: self.preload_source,
            selection_id: self.selection_id,
            created_at: at,
            outcome: None,
            outcome_at: None,
            opened_by: Some(self.opened_by),
        }
    }
}
