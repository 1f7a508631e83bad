//! A robot's episode: opening it (the memory to preload), the CPs the human defines
//! in it, and the round's outcome.

use std::sync::Arc;

use axum::Json;
use axum::extract::{Extension, State};
use axum::http::StatusCode;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{JsonBody, PathId, PatternBody};
use super::state::AppState;
use crate::auth::Principal;
use crate::config::RobotWrites;
use crate::domain::{
    Episode, NewEpisode, Outcome, Pattern, PreloadSource, Role, Status, Text, ValidationError,
    check_integer, normalize,
};
use crate::store::StoreError;

/// A participant number arrives as a JSON number from MATRX and as text elsewhere.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum ParticipantInput {
    #[schema(value_type = Text)]
    Text(String),
    Number(u32),
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct OpenEpisode {
    /// The participant, as text or as the number MATRX sends.
    #[schema(example = "4081")]
    pub participant: ParticipantInput,
    /// Round number, from 1.
    #[schema(minimum = 1, maximum = 2147483647)]
    pub round: u32,
    /// Study condition, e.g. `memory` or `control` (`control` gets no memory).
    #[serde(default)]
    #[schema(example = "memory")]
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
    check_integer("round", Some(open.round))?;
    let participant = match open.participant {
        ParticipantInput::Text(t) => Text::parse(&t, "participant")?.as_str().to_owned(),
        ParticipantInput::Number(n) => {
            check_integer("participant", Some(n))?;
            n.to_string()
        }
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
                opened_by: principal.key_id,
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
pub async fn episode(state: &AppState, id: Uuid) -> ApiResult<Arc<Episode>> {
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

/// An episode's rewards and outcome come from the robot running it: the key that
/// opened it, or an operator correcting the record.
pub fn check_owner(episode: &Episode, principal: &Principal) -> ApiResult<()> {
    if principal.role >= Role::Operator || episode.opened_by == Some(principal.key_id) {
        Ok(())
    } else {
        Err(ApiError::NotPermitted(
            "only the key that opened this episode (or an operator) may report its rewards and outcome",
        ))
    }
}

/// The status a new CP starts in: a robot's waits for an operator when
/// `cps.robot_writes = "pending"`; an operator's is active.
pub fn status_of_new_cp(state: &AppState, principal: &Principal) -> Status {
    match (principal.role, state.settings.cps.robot_writes) {
        (Role::Robot, RobotWrites::Pending) => Status::Pending,
        _ => Status::Active,
    }
}

/// After a CP write: this replica's index takes it in before the answer goes out, so
/// the writer's next request sees it. A failure here is no failure of the write; the
/// poller catches up.
pub async fn catch_up(state: &AppState) {
    if let Err(e) = state.memory.catch_up(state.store.as_ref()).await {
        tracing::warn!(error = %e.with_causes(), "the match index could not take in a write at once; the poller will");
    }
}

/// Store a CP the human defined during the episode (any input shape, the MATRX
/// editor's message too); it is linked to the episode, its participant and round,
/// and matches in this episode from the next tick on.
#[utoipa::path(post, path = "/v1/episodes/{id}/cps", tag = "robot", params(("id" = Uuid, Path)),
    request_body(content = crate::domain::PatternInputShape, content_type = "application/json"),
    responses(
        (status = 201, description = "Stored", body = Pattern),
        (status = 404, description = "No such episode", body = ErrorBody),
        (status = 409, description = "cp_num already stored", body = ErrorBody),
        (status = 422, description = "Invalid CP; `field` names the part", body = ErrorBody),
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
        .create_pattern_as(
            content,
            Some(id),
            status_of_new_cp(&state, &principal),
            &principal.actor(),
        )
        .await?;
    catch_up(&state).await;
    Ok((StatusCode::CREATED, Json(pattern)))
}

/// Report how the round ended; the episode's CPs get the outcome too.
#[utoipa::path(post, path = "/v1/episodes/{id}/outcome", tag = "robot", params(("id" = Uuid, Path)),
    request_body = Outcome,
    responses(
        (status = 200, description = "Recorded", body = Episode),
        (status = 403, description = "Not the key that opened the episode, nor an operator", body = ErrorBody),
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
    check_owner(&*episode(&state, id).await?, &principal)?;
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
    // The episode's CPs got the outcome: their new versions reach the index now.
    catch_up(&state).await;
    Ok(Json(episode))
}
