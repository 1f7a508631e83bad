//! What the MATRX robot calls: open an episode (its preload), match on every tick,
//! report rewards, store the CPs the human defines, report the round's outcome; and
//! the operator's preload pins.

use std::collections::HashSet;
use std::sync::Arc;

use axum::Json;
use axum::extract::{Extension, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use serde_json::value::RawValue;
use utoipa::ToSchema;
use uuid::Uuid;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{JsonBody, PathId, PatternBody};
use super::state::AppState;
use crate::auth::Principal;
use crate::domain::{Condition, Outcome, Pattern, Status, Text, ValidationError, normalize};
use crate::matching::{
    AgentState, FactInput, Snapshot, UcbScore, choose, normalize_facts, ucb_scores,
};
use crate::store::StoreError;
use crate::store::episodes::{Episode, NewEpisode, PreloadSource};

/// At most this many CPs are pinned at once.
pub const MAX_PINS: usize = 16;
/// Matches returned unless `limit` says otherwise, and the largest `limit`.
pub const DEFAULT_LIMIT: usize = 100;
pub const MAX_LIMIT: usize = 100_000;

/// A participant number arrives as a JSON number from MATRX and as text elsewhere.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum ParticipantInput {
    Text(String),
    Number(u64),
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OpenEpisode {
    #[schema(value_type = String, example = "4081")]
    pub participant: ParticipantInput,
    /// Round number, from 1.
    pub round: u32,
    /// Study condition, e.g. `memory` or `control` (`control` gets no memory).
    #[serde(default)]
    #[schema(value_type = Option<String>, example = "memory")]
    pub condition: Option<Text>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct SelectionInfo {
    /// `selection` (a training run's active selection), `pin` (the operator's
    /// pins), `control` or `none`.
    pub source: PreloadSource,
    pub selection_id: Option<Uuid>,
    pub run_id: Option<String>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct OpenedEpisode {
    pub id: Uuid,
    pub participant: String,
    pub round: u32,
    pub condition: Option<String>,
    /// The memory to preload: each CP in full.
    pub preload: Vec<Pattern>,
    pub selection: SelectionInfo,
}

/// The active CPs among `ids`, in order; the store is asked, not the index, so a CP
/// disabled a moment ago is already left out.
async fn active_patterns(state: &AppState, ids: &[Uuid]) -> ApiResult<Vec<Pattern>> {
    let mut out = Vec::new();
    for id in ids {
        if let Some(p) = state.store.get_pattern(*id).await?
            && p.status == Status::Active
        {
            out.push(p);
        }
    }
    Ok(out)
}

/// Open an episode: the answer carries the memory to preload.
#[utoipa::path(post, path = "/v1/episodes", tag = "robot", request_body = OpenEpisode,
    responses(
        (status = 201, description = "Opened", body = OpenedEpisode),
        (status = 422, description = "Bad participant, round or condition", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn open_episode(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    JsonBody(open): JsonBody<OpenEpisode>,
) -> ApiResult<(StatusCode, Json<OpenedEpisode>)> {
    if open.round == 0 {
        return Err(ApiError::invalid("round", "rounds count from 1"));
    }
    let participant = match open.participant {
        ParticipantInput::Text(t) => Text::parse(&t, "participant")?.as_str().to_owned(),
        ParticipantInput::Number(n) => n.to_string(),
    };
    let condition = open.condition.map(|c| c.as_str().to_owned());
    let is_control = condition
        .as_deref()
        .is_some_and(|c| normalize(c) == "control");
    let (preload, source, selection) = if is_control {
        (Vec::new(), PreloadSource::Control, None)
    } else {
        let selection = state.store.active_activation().await?;
        let from_selection = match &selection {
            Some(s) => active_patterns(&state, &s.cps).await?,
            None => Vec::new(),
        };
        if !from_selection.is_empty() {
            (from_selection, PreloadSource::Selection, selection)
        } else {
            let pinned = active_patterns(&state, &state.store.preload_pins().await?).await?;
            let source = if pinned.is_empty() {
                PreloadSource::None
            } else {
                PreloadSource::Pin
            };
            (pinned, source, None)
        }
    };
    let episode = state
        .store
        .create_episode(
            NewEpisode {
                participant,
                round: open.round,
                condition,
                preload: preload.iter().map(|p| p.id).collect(),
                preload_source: source,
                selection_id: selection.as_ref().map(|s| s.id),
            },
            &principal.actor(),
        )
        .await?;
    let episode = state.memory.remember_episode(episode);
    Ok((
        StatusCode::CREATED,
        Json(OpenedEpisode {
            id: episode.id,
            participant: episode.participant.clone(),
            round: episode.round,
            condition: episode.condition.clone(),
            preload,
            selection: SelectionInfo {
                source,
                selection_id: selection.as_ref().map(|s| s.id),
                run_id: selection.map(|s| s.run_id.to_string()),
            },
        }),
    ))
}

/// The episode from this replica's memory, or once from the store (it may have been
/// opened on another replica).
async fn episode(state: &AppState, id: Uuid) -> ApiResult<Arc<Episode>> {
    if let Some(e) = state.memory.episode(&id) {
        return Ok(e);
    }
    let episode = state
        .store
        .get_episode(id)
        .await?
        .ok_or(ApiError::NotFound("episode"))?;
    Ok(state.memory.remember_episode(episode))
}

/// One tick's observations.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MatchRequest {
    pub facts: Vec<FactInput>,
    /// Most matches to return (default 100); `total` counts them all.
    #[serde(default)]
    pub limit: Option<usize>,
    /// Add a per-condition truth table to each match, and `near_misses`.
    #[serde(default)]
    pub explain: bool,
}

/// A tick inside an episode: may carry what the agent executes and its state.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EpisodeMatchRequest {
    pub facts: Vec<FactInput>,
    #[serde(default)]
    pub limit: Option<usize>,
    #[serde(default)]
    pub explain: bool,
    /// The CP the agent is executing, if any.
    #[serde(default)]
    pub executing_cp: Option<Uuid>,
    /// The agent's state; with it the answer carries a `decision`.
    #[serde(default)]
    pub state: Option<AgentState>,
}

#[derive(Serialize)]
struct ConditionTruth<'a> {
    condition: &'a Condition,
    /// Index of the first fact that satisfied the condition; `null`: none did.
    fact: Option<usize>,
}

#[derive(Serialize)]
struct MatchOut<'a> {
    cp: &'a RawValue,
    score: f64,
    preloaded: bool,
    end_conditions_hold: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    conditions: Option<Vec<ConditionTruth<'a>>>,
}

#[derive(Serialize)]
struct NearMiss<'a> {
    cp_id: Uuid,
    name: &'a str,
    conditions: Vec<ConditionTruth<'a>>,
}

#[derive(Serialize)]
struct MatchAnswer<'a> {
    matches: Vec<MatchOut<'a>>,
    total: usize,
    /// The store change the index reflects.
    index_seq: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    near_misses: Option<Vec<NearMiss<'a>>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    decision: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    decision_scores: Option<Vec<UcbScore>>,
}

/// `MatchAnswer` as OpenAPI sees it.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct MatchResponse {
    /// CPs that hold, best first: preloaded/pinned, then success, then fewer
    /// remaining rocks, then more conditions.
    matches: Vec<MatchItem>,
    /// How many CPs hold (before `limit`).
    total: usize,
    index_seq: u64,
    /// With `explain`: CPs of which some condition held but not all.
    near_misses: Option<Vec<NearMissDoc>>,
    /// `continue`, `stop`, `start <id>` or `none` (episode match with `state` or `executing_cp`).
    decision: Option<String>,
    /// n, mean and UCB of the first `limit` candidates, in match order.
    decision_scores: Option<Vec<UcbScore>>,
}

#[derive(ToSchema)]
#[allow(dead_code)]
pub struct MatchItem {
    cp: Pattern,
    /// Ordering key, higher first.
    score: f64,
    preloaded: bool,
    end_conditions_hold: bool,
    /// With `explain`: per condition, the index of the fact that satisfied it or null.
    conditions: Option<Vec<ConditionTruthDoc>>,
}

#[derive(ToSchema)]
#[allow(dead_code)]
pub struct ConditionTruthDoc {
    condition: Condition,
    fact: Option<usize>,
}

#[derive(ToSchema)]
#[allow(dead_code)]
pub struct NearMissDoc {
    cp_id: Uuid,
    name: String,
    conditions: Vec<ConditionTruthDoc>,
}

/// A tick's JSON body, deserialised straight from the bytes (no intermediate
/// `serde_json::Value`: this path runs 20 times a second per robot). Syntax errors
/// are 400, a wrong type or unknown field 422 naming the JSON path, as `JsonBody`.
pub struct TickBody<T>(pub T);

impl<S: Send + Sync, T: serde::de::DeserializeOwned> axum::extract::FromRequest<S> for TickBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: axum::extract::Request, state: &S) -> Result<Self, Self::Rejection> {
        let is_json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.split(';').next())
            .is_some_and(|m| {
                let m = m.trim();
                m.eq_ignore_ascii_case("application/json") || m.ends_with("+json")
            });
        if !is_json {
            return Err(ApiError::UnsupportedMediaType);
        }
        let bytes = super::extract::body_bytes(req, state).await?;
        let mut de = serde_json::Deserializer::from_slice(&bytes);
        let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            if matches!(e.inner().classify(), serde_json::error::Category::Data) {
                let path = e.path().to_string();
                let reason = e.inner().to_string();
                let named = reason
                    .strip_prefix("missing field `")
                    .and_then(|r| r.split('`').next());
                let field = match (path.as_str(), named) {
                    (".", Some(name)) => name.to_owned(),
                    (".", None) => String::new(),
                    (parent, Some(name)) => format!("{parent}.{name}"),
                    (parent, None) => parent.to_owned(),
                };
                // serde_json appends " at line 1 column 9"; the field says where.
                let reason = reason
                    .rsplit_once(" at line ")
                    .map_or(reason.as_str(), |(r, _)| r)
                    .to_owned();
                ApiError::invalid(field, reason)
            } else {
                ApiError::MalformedBody(format!("body is not valid JSON: {}", e.inner()))
            }
        })?;
        de.end()
            .map_err(|e| ApiError::MalformedBody(format!("body is not valid JSON: {e}")))?;
        Ok(TickBody(value))
    }
}

fn truth<'a>(conditions: &'a [Condition], table: &[Option<usize>]) -> Vec<ConditionTruth<'a>> {
    conditions
        .iter()
        .zip(table)
        .map(|(condition, fact)| ConditionTruth {
            condition,
            fact: *fact,
        })
        .collect()
}

fn json_response(bytes: Vec<u8>) -> Response {
    let mut response = bytes.into_response();
    response.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    response
}

struct Tick<'a> {
    facts: &'a [FactInput],
    limit: Option<usize>,
    explain: bool,
    preferred: &'a HashSet<Uuid>,
    executing_cp: Option<Uuid>,
    state: Option<(AgentState, Arc<crate::store::episodes::RewardTable>)>,
}

fn answer_tick(snapshot: &Snapshot, tick: Tick<'_>) -> ApiResult<Response> {
    let limit = tick.limit.unwrap_or(DEFAULT_LIMIT);
    if limit == 0 || limit > MAX_LIMIT {
        return Err(ApiError::invalid(
            "limit",
            format!("must be 1..={MAX_LIMIT}"),
        ));
    }
    if let Some((agent, _)) = &tick.state {
        agent.validate("state")?;
    }
    let facts = normalize_facts(tick.facts)?;
    let found = snapshot.query(&facts, tick.preferred, tick.explain, limit);
    let total = found.hits.len();
    let (decision, decision_scores) = match (tick.executing_cp, &tick.state) {
        (Some(executing), _) => {
            let done = snapshot
                .get(&executing)
                .is_none_or(|entry| snapshot.end_conditions_hold(entry, &facts));
            (
                Some(if done {
                    "stop".to_owned()
                } else {
                    "continue".to_owned()
                }),
                None,
            )
        }
        (None, Some((agent, rewards))) => {
            let holding: Vec<Uuid> = found.hits.iter().map(|h| h.entry.pattern.id).collect();
            let scores = ucb_scores(&holding, rewards.get(&agent.key()));
            let decision =
                choose(&scores).map_or_else(|| "none".to_owned(), |cp| format!("start {cp}"));
            // The scores of the candidates returned, not of every CP that holds.
            (
                Some(decision),
                Some(scores.into_iter().take(limit).collect()),
            )
        }
        (None, None) => (None, None),
    };
    let matches = found
        .hits
        .iter()
        .take(limit)
        .map(|hit| MatchOut {
            cp: &hit.entry.json,
            score: hit.score,
            preloaded: hit.preferred,
            end_conditions_hold: hit.end_conditions_hold,
            conditions: hit
                .truth
                .as_ref()
                .map(|t| truth(&hit.entry.pattern.content.situation, t)),
        })
        .collect();
    let near_misses = tick.explain.then(|| {
        found
            .near_misses
            .iter()
            .map(|(entry, table)| NearMiss {
                cp_id: entry.pattern.id,
                name: entry.pattern.content.name.as_str(),
                conditions: truth(&entry.pattern.content.situation, table),
            })
            .collect()
    });
    let answer = MatchAnswer {
        matches,
        total,
        index_seq: snapshot.seq,
        near_misses,
        decision,
        decision_scores,
    };
    // Sized for the CPs' JSON up front: a 20-CP answer is ~20 KB, grown by doubling otherwise.
    let cps_len: usize = answer.matches.iter().map(|m| m.cp.get().len()).sum();
    let mut bytes = Vec::with_capacity(cps_len + 256 * (answer.matches.len() + 1));
    serde_json::to_writer(&mut bytes, &answer).map_err(|e| ApiError::Internal(e.to_string()))?;
    Ok(json_response(bytes))
}

/// Which CPs hold in this tick's situation, with the episode's preload first and,
/// given `state`, which CP to start.
#[utoipa::path(post, path = "/v1/episodes/{id}/match", tag = "robot", params(("id" = Uuid, Path)),
    request_body = EpisodeMatchRequest,
    responses(
        (status = 200, description = "CPs that hold, best first", body = MatchResponse),
        (status = 404, description = "No such episode", body = ErrorBody),
        (status = 422, description = "Malformed facts; `field` names the culprit", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn episode_match(
    State(state): State<AppState>,
    PathId(id): PathId,
    TickBody(request): TickBody<EpisodeMatchRequest>,
) -> ApiResult<Response> {
    let episode = episode(&state, id).await?;
    let preferred: HashSet<Uuid> = episode.preload.iter().copied().collect();
    let snapshot = state.memory.index.snapshot();
    answer_tick(
        &snapshot,
        Tick {
            facts: &request.facts,
            limit: request.limit,
            explain: request.explain,
            preferred: &preferred,
            executing_cp: request.executing_cp,
            state: request.state.map(|s| (s, state.memory.rewards())),
        },
    )
}

/// Which CPs hold in a situation, outside any episode (pinned CPs first).
#[utoipa::path(post, path = "/v1/match", tag = "robot", request_body = MatchRequest,
    responses(
        (status = 200, description = "CPs that hold, best first", body = MatchResponse),
        (status = 422, description = "Malformed facts; `field` names the culprit", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn stateless_match(
    State(state): State<AppState>,
    TickBody(request): TickBody<MatchRequest>,
) -> ApiResult<Response> {
    let pins = state.memory.pins();
    let snapshot = state.memory.index.snapshot();
    answer_tick(
        &snapshot,
        Tick {
            facts: &request.facts,
            limit: request.limit,
            explain: request.explain,
            preferred: &pins,
            executing_cp: None,
            state: None,
        },
    )
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RewardReport {
    pub cp: Uuid,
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
        (status = 404, description = "No such episode", body = ErrorBody),
        (status = 422, description = "Bad CP, state or reward", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn report_reward(
    State(state): State<AppState>,
    PathId(id): PathId,
    JsonBody(report): JsonBody<RewardReport>,
) -> ApiResult<Json<RewardStats>> {
    episode(&state, id).await?;
    report.state.validate("state")?;
    if !report.reward.is_finite() || report.reward.abs() > 1e9 {
        return Err(ApiError::invalid(
            "reward",
            "must be a finite number within ±1e9",
        ));
    }
    if state.store.get_pattern(report.cp).await?.is_none() {
        return Err(ApiError::invalid("cp", format!("no CP {}", report.cp)));
    }
    let key = report.state.key();
    let stat = state
        .store
        .add_reward(&key, report.cp, report.reward)
        .await?;
    state.memory.note_reward(&key, report.cp, stat);
    Ok(Json(RewardStats {
        cp: report.cp,
        state: key,
        n: stat.n,
        mean: stat.mean(),
    }))
}

/// Store a CP the human defined during the episode (either input shape); it is
/// linked to the episode, its participant and round.
#[utoipa::path(post, path = "/v1/episodes/{id}/cps", tag = "robot", params(("id" = Uuid, Path)),
    request_body(content = super::cps::PatternInputShape, content_type = "application/json"),
    responses(
        (status = 201, description = "Stored", body = Pattern),
        (status = 404, description = "No such episode", body = ErrorBody),
        (status = 409, description = "cp_num already stored", body = ErrorBody),
        (status = 422, description = "Invalid CP", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn add_episode_cp(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
    PatternBody(mut content): PatternBody,
) -> ApiResult<(StatusCode, Json<Pattern>)> {
    let episode = episode(&state, id).await?;
    content.participant =
        Some(Text::parse(&episode.participant, "participant").map_err(ApiError::Invalid)?);
    content.round = Some(episode.round);
    // A CP stored after the round ended gets its outcome at once.
    if let Some(o) = episode.outcome
        && let (Some(time_elapsed), Some(remaining_rocks), Some(victim_harm), Some(success)) =
            (o.time_elapsed, o.remaining_rocks, o.victim_harm, o.success)
    {
        let ticks_lasted = content.outcome.map_or(0, |c| c.ticks_lasted);
        content.outcome = Some(Outcome {
            time_elapsed,
            ticks_lasted,
            remaining_rocks,
            victim_harm,
            success,
        });
    }
    let pattern = state
        .store
        .create_pattern(content, Some(id), &principal.actor())
        .await?;
    Ok((StatusCode::CREATED, Json(pattern)))
}

/// Report how the round ended; the episode's CPs get the outcome too.
#[utoipa::path(post, path = "/v1/episodes/{id}/outcome", tag = "robot", params(("id" = Uuid, Path)),
    request_body = Outcome,
    responses(
        (status = 200, description = "Recorded", body = Episode),
        (status = 404, description = "No such episode", body = ErrorBody),
        (status = 409, description = "The episode already has an outcome", body = ErrorBody),
        (status = 422, description = "Bad outcome", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn report_outcome(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
    JsonBody(outcome): JsonBody<Outcome>,
) -> ApiResult<Json<Episode>> {
    outcome.validate("").map_err(|e| {
        ApiError::Invalid(ValidationError::new(
            e.field.trim_start_matches('.'),
            e.reason,
        ))
    })?;
    let episode = state
        .store
        .record_outcome(id, outcome, &principal.actor())
        .await
        .map_err(|e| match e {
            StoreError::NotFound => ApiError::NotFound("episode"),
            other => other.into(),
        })?;
    state.memory.remember_episode(episode.clone());
    Ok(Json(episode))
}

#[derive(Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Preload {
    /// CP ids, in order; each must be an active CP.
    pub cps: Vec<Uuid>,
}

/// Pin the CPs robots preload when no training selection is active.
#[utoipa::path(put, path = "/v1/preload", tag = "robot", request_body = Preload,
    responses(
        (status = 200, description = "Pinned", body = Preload),
        (status = 422, description = "Unknown or disabled CP; `field` names it", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn put_preload(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    JsonBody(preload): JsonBody<Preload>,
) -> ApiResult<Json<Preload>> {
    if preload.cps.len() > MAX_PINS {
        return Err(ApiError::invalid("cps", format!("at most {MAX_PINS} CPs")));
    }
    let mut seen = HashSet::new();
    for (i, id) in preload.cps.iter().enumerate() {
        if !seen.insert(*id) {
            return Err(ApiError::invalid(format!("cps[{i}]"), "listed twice"));
        }
        match state.store.get_pattern(*id).await? {
            None => {
                return Err(ApiError::invalid(
                    format!("cps[{i}]"),
                    format!("no CP {id}"),
                ));
            }
            Some(p) if p.status != Status::Active => {
                return Err(ApiError::invalid(
                    format!("cps[{i}]"),
                    format!("CP {id} is disabled"),
                ));
            }
            Some(_) => {}
        }
    }
    state
        .store
        .set_preload_pins(&preload.cps, &principal.actor())
        .await?;
    state.memory.set_pins(preload.cps.iter().copied());
    Ok(Json(preload))
}

/// The pinned CPs (as stored; a pinned CP disabled since is not preloaded).
#[utoipa::path(get, path = "/v1/preload", tag = "robot",
    responses((status = 200, description = "The pins", body = Preload)),
    security(("api_key" = ["operator"])))]
pub async fn get_preload(State(state): State<AppState>) -> ApiResult<Json<Preload>> {
    Ok(Json(Preload {
        cps: state.store.preload_pins().await?,
    }))
}
