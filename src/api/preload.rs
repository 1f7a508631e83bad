//! The operator's preload pins: what robots get at episode start when no training
//! selection is active.

use std::collections::HashSet;

use axum::Json;
use axum::extract::{Extension, State};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::JsonBody;
use super::state::AppState;
use crate::auth::Principal;
use crate::domain::Status;

/// At most this many CPs are pinned at once.
pub const MAX_PINS: usize = 16;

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
