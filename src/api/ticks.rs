//! The tick: which CPs hold for what the robot observes now, and what it should do.
//! The policy lives in [`crate::matching::tick`]; this reads the request and writes
//! the answer.

use std::collections::HashSet;

use axum::extract::State;
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::ToSchema;
use uuid::Uuid;

use super::episodes::episode;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{JsonBody, PathId};
use super::state::AppState;
use crate::domain::CpRef;
use crate::matching::tick::{self, TickAnswer};
use crate::matching::{AgentState, FactInput, Memory, Scope, Tick};

/// What a match may add to each CP it lists.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Include {
    /// The CP in full.
    Cp,
}

/// One tick's observations, outside any episode.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MatchRequest {
    pub facts: Vec<FactInput>,
    /// Most matches to return, 1..=100000 (default 100); `total` counts them all.
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100000)]
    pub limit: Option<usize>,
    /// Add a per-condition truth table to each match, and `near_misses`.
    #[serde(default)]
    pub explain: bool,
    /// `["cp"]`: each match carries its CP in full.
    #[serde(default)]
    pub include: Vec<Include>,
}

/// A tick inside an episode: may carry what the agent executes and its state.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EpisodeMatchRequest {
    pub facts: Vec<FactInput>,
    #[serde(default)]
    #[schema(minimum = 1, maximum = 100000)]
    pub limit: Option<usize>,
    #[serde(default)]
    pub explain: bool,
    #[serde(default)]
    pub include: Vec<Include>,
    /// `memory` (default): the preload and the team's own CPs; `all`: every active CP.
    #[serde(default)]
    pub scope: Scope,
    /// The CP the agent is executing, by id, cp_num or name: the answer says `continue`
    /// or `stop` (with `stop_reason`).
    #[serde(default)]
    #[schema(value_type = Option<String>, example = "Rock to the right")]
    pub executing_cp: Option<CpRef>,
    /// The agent's state; with it (and no `executing_cp`) the answer says what to start.
    #[serde(default)]
    pub state: Option<AgentState>,
}

fn json_answer(answer: &TickAnswer<'_>) -> ApiResult<Response> {
    // Sized up front: compact answers are ~150 bytes a match, bodies ~1 KB.
    let per_match = if answer.matches.iter().any(|m| m.cp.is_some()) {
        1200
    } else {
        160
    };
    let mut bytes = Vec::with_capacity(256 + per_match * answer.matches.len());
    serde_json::to_writer(&mut bytes, answer).map_err(|e| ApiError::Internal(e.to_string()))?;
    let mut response = bytes.into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    Ok(response)
}

/// Which CPs of the robot's memory hold in this tick's situation, best first; with
/// `executing_cp` whether to go on with it, with `state` which CP to start.
#[utoipa::path(post, path = "/v1/episodes/{id}/match", tag = "robot", params(("id" = Uuid, Path)),
    request_body = EpisodeMatchRequest,
    responses(
        (status = 200, description = "CPs that hold, best first", body = TickAnswer),
        (status = 404, description = "No such episode", body = ErrorBody),
        (status = 422, description = "Malformed facts, or an `executing_cp` not in the episode's memory; `field` names the culprit", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn episode_match(
    State(state): State<AppState>,
    PathId(id): PathId,
    JsonBody(request): JsonBody<EpisodeMatchRequest>,
) -> ApiResult<Response> {
    let episode = episode(&state, id).await?;
    let preload: HashSet<Uuid> = episode.preload.iter().copied().collect();
    let snapshot = state.memory.index.snapshot();
    let rewards = request.state.map(|_| state.memory.rewards());
    let answer = tick::answer(
        &snapshot,
        Tick {
            facts: &request.facts,
            limit: request.limit,
            explain: request.explain,
            include_cp: request.include.contains(&Include::Cp),
            scope: request.scope,
            memory: Memory {
                preload: &preload,
                participant: Some(&episode.participant),
            },
            executing: request.executing_cp.as_ref(),
            state: request.state.zip(rewards.as_deref()),
        },
    )?;
    json_answer(&answer)
}

/// Which CPs hold in a situation, outside any episode: every active CP, the pinned
/// ones first.
#[utoipa::path(post, path = "/v1/match", tag = "robot", request_body = MatchRequest,
    responses(
        (status = 200, description = "CPs that hold, best first", body = TickAnswer),
        (status = 422, description = "Malformed facts; `field` names the culprit", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn stateless_match(
    State(state): State<AppState>,
    JsonBody(request): JsonBody<MatchRequest>,
) -> ApiResult<Response> {
    let pins = state.memory.pins();
    let snapshot = state.memory.index.snapshot();
    let answer = tick::answer(
        &snapshot,
        Tick {
            facts: &request.facts,
            limit: request.limit,
            explain: request.explain,
            include_cp: request.include.contains(&Include::Cp),
            scope: Scope::All,
            memory: Memory {
                preload: &pins,
                participant: None,
            },
            executing: None,
            state: None,
        },
    )?;
    json_answer(&answer)
}
