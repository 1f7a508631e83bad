//! Rewards: how well a CP did in a state, for the UCB choice of what to start.

use axum::Json;
use axum::extract::{Extension, State};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::episodes::{check_owner, episode};
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{JsonBody, PathId};
use super::state::AppState;
use crate::auth::Principal;
use crate::domain::CpRef;
use crate::matching::{AgentState, Memory};

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RewardReport {
    /// The CP, by id, cp_num or its name in the episode's memory.
    #[schema(value_type = String, example = "Rock to the right")]
    pub cp: CpRef,
    pub state: AgentState,
    /// Any finite number; higher is better.
    pub reward: f64,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct RewardStats {
    pub cp: Uuid,
    pub state: String,
    pub n: u64,
    pub mean: f64,
}

/// Report a reward for a CP in a state; the statistics serve every episode and robot.
#[utoipa::path(post, path = "/v1/episodes/{id}/reward", tag = "robot", params(("id" = Uuid, Path)),
    request_body = RewardReport,
    responses(
        (status = 200, description = "The CP's statistics in this state", body = RewardStats),
        (status = 403, description = "Not the key that opened the episode, nor an operator", body = ErrorBody),
        (status = 404, description = "No such episode", body = ErrorBody),
        (status = 422, description = "Bad CP, state or reward", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn report_reward(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
    JsonBody(report): JsonBody<RewardReport>,
) -> ApiResult<Json<RewardStats>> {
    let episode = episode(&state, id).await?;
    check_owner(&episode, &principal)?;
    report.state.validate("state")?;
    if !report.reward.is_finite() || report.reward.abs() > 1e9 {
        return Err(ApiError::invalid(
            "reward",
            "must be a finite number within ±1e9",
        ));
    }
    let preload = episode.preload.iter().copied().collect();
    let cp = state.memory.index.snapshot().resolve(
        &report.cp,
        &Memory {
            preload: &preload,
            participant: Some(&episode.participant),
        },
        "cp",
    )?;
    if state.store.get_pattern(cp).await?.is_none() {
        return Err(ApiError::invalid("cp", format!("no CP {cp}")));
    }
    let key = report.state.key();
    let stat = state.store.add_reward(&key, cp, report.reward).await?;
    state.memory.note_reward(&key, cp, stat);
    Ok(Json(RewardStats {
        cp,
        state: key,
        n: stat.n,
        mean: stat.mean(),
    }))
}
