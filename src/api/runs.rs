//! Training runs as jobs: request, follow, cancel, activate or reject; the active selection;
//! and CPs similar to a CP in the latest run's embedding space.

use axum::Json;
use axum::extract::{Extension, FromRequest, Path, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use uuid::Uuid;

use super::cps::page_request;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{JsonBody, PathId, QueryParams};
use super::state::AppState;
use crate::auth::Principal;
use crate::domain::{Activation, RunOverrides, RunStatus, Text, TrainingRun, Trigger};
use crate::jobs::{self, ActivationError, SubmitError};
use crate::store::{Page, StoreError};

/// The plots a succeeded run has.
pub const PLOTS: [&str; 2] = crate::domain::RUN_PLOTS;
/// What a plot may load and do when a browser opens it: its own inline styles, no more.
pub const PLOT_CSP: &str = "default-src 'none'; style-src 'unsafe-inline'; sandbox";

/// A run as the API shows it: the stored run, its freshest progress, links to its plots.
#[derive(Debug, Serialize, ToSchema)]
pub struct RunView {
    #[serde(flatten)]
    pub run: TrainingRun,
    /// `name -> URL` of the run's SVG plots, once it succeeded.
    pub plots: std::collections::BTreeMap<String, String>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct RunPage {
    pub items: Vec<RunView>,
    pub next_cursor: Option<String>,
}

fn view(state: &AppState, mut run: TrainingRun) -> RunView {
    if let Some(live) = state.jobs.live_progress(run.id) {
        run.progress = live;
    }
    let plots = if run.status == RunStatus::Succeeded {
        PLOTS
            .iter()
            .map(|name| {
                (
                    name.trim_end_matches(".svg").to_owned(),
                    format!("/v1/training-runs/{}/plots/{name}", run.id),
                )
            })
            .collect()
    } else {
        Default::default()
    };
    RunView { run, plots }
}

fn run_not_found(e: StoreError) -> ApiError {
    match e {
        StoreError::NotFound => ApiError::NotFound("training run"),
        other => other.into(),
    }
}

impl From<ActivationError> for ApiError {
    fn from(e: ActivationError) -> Self {
        match e {
            ActivationError::Store(e) => run_not_found(e),
            other => ApiError::Conflict(other.to_string()),
        }
    }
}

/// Request a training run (optionally with `epochs`, `seed`, `k`, `runs`, `encoder`); it runs in the
/// background, one at a time.
#[utoipa::path(post, path = "/v1/training-runs", tag = "training",
    request_body(content = Option<RunOverrides>, description = "Optional overrides; an empty body trains with the defaults"),
    responses(
        (status = 202, description = "Queued", body = RunView),
        (status = 409, description = "A run is already queued or running and the service refuses a second", body = ErrorBody),
        (status = 422, description = "Bad override", body = ErrorBody),
        (status = 503, description = "Training cannot run here (e.g. no encoder model)", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn create_run(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    req: Request,
) -> ApiResult<(StatusCode, HeaderMap, Json<RunView>)> {
    let empty = req
        .headers()
        .get(header::CONTENT_LENGTH)
        .is_some_and(|v| v == "0")
        || (req.headers().get(header::CONTENT_TYPE).is_none()
            && req.headers().get(header::TRANSFER_ENCODING).is_none());
    let overrides = if empty {
        RunOverrides::default()
    } else {
        // `null` is the JSON for "no overrides", as the optional body's schema allows.
        let JsonBody(overrides) =
            JsonBody::<Option<RunOverrides>>::from_request(req, &state).await?;
        overrides.unwrap_or_default()
    };
    let overrides = overrides.validated().map_err(ApiError::Invalid)?;
    let encoder = overrides.encoder.unwrap_or(state.jobs.settings().encoder);
    state.jobs.ready(encoder).map_err(ApiError::Unavailable)?;
    let run = state
        .jobs
        .submit(Trigger::Manual, overrides, &principal.actor())
        .await
        .map_err(|e| match e {
            SubmitError::Busy(_) => ApiError::Conflict(e.to_string()),
            SubmitError::Store(e) => e.into(),
        })?;
    let mut headers = HeaderMap::new();
    if let Ok(location) = HeaderValue::from_str(&format!("/v1/training-runs/{}", run.id)) {
        headers.insert(header::LOCATION, location);
    }
    Ok((StatusCode::ACCEPTED, headers, Json(view(&state, run))))
}

#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct RunListQuery {
    pub cursor: Option<String>,
    /// Page size, 1..=500 (default 50).
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<usize>,
}

/// Training runs, newest first.
#[utoipa::path(get, path = "/v1/training-runs", tag = "training", params(RunListQuery),
    responses((status = 200, description = "A page of runs", body = RunPage)),
    security(("api_key" = ["operator"])))]
pub async fn list_runs(
    State(state): State<AppState>,
    QueryParams(query): QueryParams<RunListQuery>,
) -> ApiResult<Json<RunPage>> {
    let page = page_request(query.cursor.as_deref(), query.limit)?;
    let Page { items, next_cursor } = state.store.list_runs(page).await?;
    let items = items.into_iter().map(|run| view(&state, run)).collect();
    Ok(Json(RunPage { items, next_cursor }))
}

/// One run: status, progress (phase, epoch, loss, accuracy), timings, and when done its
/// clusters, selection and plots.
#[utoipa::path(get, path = "/v1/training-runs/{id}", tag = "training", params(("id" = Uuid, Path)),
    responses(
        (status = 200, description = "The run", body = RunView),
        (status = 404, description = "No such run", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn get_run(
    State(state): State<AppState>,
    PathId(id): PathId,
) -> ApiResult<Json<RunView>> {
    let run = state.store.get_run(id).await.map_err(run_not_found)?;
    Ok(Json(view(&state, run)))
}

/// A succeeded run's plot: `loss.svg` (loss and accuracy per epoch) or `clusters.svg`
/// (t-SNE of the graph embeddings by cluster, the selected CP marked).
#[utoipa::path(get, path = "/v1/training-runs/{id}/plots/{name}", tag = "training",
    params(("id" = Uuid, Path), ("name" = String, Path, description = "`loss.svg` or `clusters.svg`")),
    responses(
        (status = 200, description = "SVG", content_type = "image/svg+xml", body = String),
        (status = 404, description = "No such run or plot", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn get_plot(
    State(state): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> ApiResult<Response> {
    let id = Uuid::parse_str(&id).map_err(|_| ApiError::invalid("id", "not a UUID"))?;
    if !PLOTS.contains(&name.as_str()) {
        return Err(ApiError::NotFound("plot"));
    }
    let svg = state.store.get_plot(id, &name).await.map_err(|e| match e {
        StoreError::NotFound => ApiError::NotFound("plot"),
        other => other.into(),
    })?;
    Ok((
        [
            (header::CONTENT_TYPE, "image/svg+xml"),
            // An SVG opened on its own is a document that could run script: it may not.
            (header::CONTENT_SECURITY_POLICY, PLOT_CSP),
        ],
        svg,
    )
        .into_response())
}

/// Cancel a queued or running run; a running one stops within an epoch and activates nothing.
#[utoipa::path(post, path = "/v1/training-runs/{id}/cancel", tag = "training", params(("id" = Uuid, Path)),
    responses(
        (status = 202, description = "Cancelled, or asked to stop", body = RunView),
        (status = 404, description = "No such run", body = ErrorBody),
        (status = 409, description = "The run has already finished", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn cancel_run(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
) -> ApiResult<(StatusCode, Json<RunView>)> {
    let run = state
        .jobs
        .cancel(id, &principal.actor())
        .await
        .map_err(run_not_found)?;
    Ok((StatusCode::ACCEPTED, Json(view(&state, run))))
}

/// Make a succeeded run's selection the one new episodes preload.
#[utoipa::path(post, path = "/v1/training-runs/{id}/activate", tag = "training", params(("id" = Uuid, Path)),
    responses(
        (status = 200, description = "Active", body = Activation),
        (status = 404, description = "No such run", body = ErrorBody),
        (status = 409, description = "Not succeeded, rejected, or its CP was disabled meanwhile", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn activate_run(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
) -> ApiResult<Json<Activation>> {
    Ok(Json(
        jobs::activate(state.store.as_ref(), id, &principal.actor()).await?,
    ))
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Rejection {
    pub reason: Text,
}

/// Turn down a succeeded run's selection, with a reason.
#[utoipa::path(post, path = "/v1/training-runs/{id}/reject", tag = "training", params(("id" = Uuid, Path)),
    request_body = Rejection,
    responses(
        (status = 200, description = "Rejected", body = RunView),
        (status = 404, description = "No such run", body = ErrorBody),
        (status = 409, description = "Not succeeded, or it is the active selection", body = ErrorBody),
        (status = 422, description = "Reason missing", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn reject_run(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
    JsonBody(rejection): JsonBody<Rejection>,
) -> ApiResult<Json<RunView>> {
    jobs::reject(
        state.store.as_ref(),
        id,
        rejection.reason.as_str(),
        &principal.actor(),
    )
    .await?;
    let run = state.store.get_run(id).await.map_err(run_not_found)?;
    Ok(Json(view(&state, run)))
}

#[derive(Debug, Serialize, ToSchema)]
pub struct SelectionView {
    /// What new episodes preload now; `null` until a run is activated.
    pub active: Option<Activation>,
    /// Every activation, newest first.
    pub history: Vec<Activation>,
}

/// The active selection, which run it came from and who activated it, and the history.
#[utoipa::path(get, path = "/v1/selection", tag = "training",
    responses((status = 200, description = "Active selection and history", body = SelectionView)),
    security(("api_key" = ["operator"])))]
pub async fn get_selection(State(state): State<AppState>) -> ApiResult<Json<SelectionView>> {
    let active = state.store.active_activation().await?;
    let history = state.store.activation_history().await?;
    Ok(Json(SelectionView { active, history }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct SimilarQuery {
    /// How many neighbours, 1..=50 (default 5).
    #[param(minimum = 1, maximum = 50)]
    pub k: Option<usize>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Neighbour {
    pub cp: Uuid,
    pub name: String,
    pub cluster: u32,
    /// Euclidean distance of the graph embeddings.
    pub distance: f32,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Similar {
    pub cp: Uuid,
    pub run_id: Uuid,
    pub cluster: u32,
    pub neighbours: Vec<Neighbour>,
}

/// The CPs nearest a CP in the latest succeeded run's graph-embedding space.
#[utoipa::path(get, path = "/v1/cps/{id}/similar", tag = "training", params(("id" = Uuid, Path), SimilarQuery),
    responses(
        (status = 200, description = "Nearest CPs, nearest first", body = Similar),
        (status = 404, description = "No run yet, or the CP was not in it", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn similar_cps(
    State(state): State<AppState>,
    PathId(id): PathId,
    QueryParams(query): QueryParams<SimilarQuery>,
) -> ApiResult<Json<Similar>> {
    let k = query.k.unwrap_or(5);
    if !(1..=50).contains(&k) {
        return Err(ApiError::invalid("k", "must be 1..=50"));
    }
    let run = state
        .store
        .latest_succeeded_run()
        .await?
        .ok_or(ApiError::NotFound("succeeded training run"))?;
    let Some(me) = run.embeddings.iter().find(|e| e.cp == id) else {
        return Err(ApiError::NotFound("CP in the latest training run"));
    };
    let distance = |v: &[f32]| {
        me.vector
            .iter()
            .zip(v)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>()
            .sqrt()
    };
    let mut nearest: Vec<_> = run
        .embeddings
        .iter()
        .filter(|e| e.cp != id)
        .map(|e| (distance(&e.vector), e))
        .collect();
    // Ties (identical graphs) are broken by CP id so the answer is stable.
    nearest.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cp.cmp(&b.1.cp)));
    let mut neighbours = Vec::with_capacity(k);
    for (distance, e) in nearest.into_iter().take(k) {
        let name = state
            .store
            .get_pattern(e.cp)
            .await?
            .map_or_else(|| "(deleted)".to_owned(), |p| p.content.name.to_string());
        neighbours.push(Neighbour {
            cp: e.cp,
            name,
            cluster: e.cluster,
            distance,
        });
    }
    Ok(Json(Similar {
        cp: id,
        run_id: run.id,
        cluster: me.cluster,
        neighbours,
    }))
}
