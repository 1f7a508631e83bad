//! The operator console: static pages of our own, embedded in the binary, that talk to
//! the JSON API with the key the operator signs in with (held in the page's memory only).
//!
//! Pages and assets are open (they hold no data); every datum they show comes from the
//! API, which checks the key and role itself. `GET /v1/cps/count` is the one route the
//! console needs that the API lacked: the list page shows how many CPs match its filters.

use axum::Json;
use axum::Router;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::get;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use crate::api::cps::pattern_filter;
use crate::api::error::{ApiError, ApiResult, ErrorBody};
use crate::api::extract::QueryParams;
use crate::api::{AppState, auth};
use crate::domain::Status;

/// No inline script or style, nothing from another origin; plots arrive as `blob:` images.
const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; \
                   connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

/// The single page every console address serves; `app.js` routes by the path.
const INDEX: &str = include_str!("assets/index.html");

/// `(name, media type, body)` of each asset.
const ASSETS: &[(&str, &str, &str)] = &[
    (
        "app.css",
        "text/css; charset=utf-8",
        include_str!("assets/app.css"),
    ),
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/app.js"),
    ),
    (
        "ui.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/ui.js"),
    ),
    (
        "cps.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/cps.js"),
    ),
    (
        "cp.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/cp.js"),
    ),
    (
        "match.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/match.js"),
    ),
    (
        "training.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/training.js"),
    ),
    (
        "study.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/study.js"),
    ),
    (
        "audit.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/audit.js"),
    ),
    (
        "admin.js",
        "text/javascript; charset=utf-8",
        include_str!("assets/admin.js"),
    ),
    (
        "version.json",
        "application/json",
        concat!("{\"version\":\"", env!("CARGO_PKG_VERSION"), "\"}"),
    ),
];

pub fn router(state: AppState) -> Router<AppState> {
    let count = Router::new()
        .route("/v1/cps/count", get(count_cps))
        .route_layer(axum::middleware::from_fn_with_state(
            state,
            auth::require_operator,
        ));
    Router::new()
        .route(
            "/console",
            get(|| async { Redirect::permanent("/console/") }),
        )
        .route("/console/", get(page))
        .route("/console/assets/{name}", get(asset))
        .route("/console/{*page}", get(page))
        .merge(count)
}

fn served(media_type: &'static str, body: &'static str) -> Response {
    let mut response = ([(header::CONTENT_TYPE, media_type)], body).into_response();
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    // Small files: revalidating each load keeps a page and its scripts from one build.
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    response
}

async fn page() -> Response {
    served("text/html; charset=utf-8", INDEX)
}

async fn asset(Path(name): Path<String>) -> Response {
    match ASSETS.iter().find(|(n, _, _)| *n == name) {
        Some((_, media_type, body)) => served(media_type, body),
        None => ApiError::NotFound("console file").into_response(),
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct CountQuery {
    /// `active` or `disabled`.
    pub status: Option<Status>,
    pub participant: Option<String>,
    #[param(maximum = 2147483647)]
    pub round: Option<u32>,
    #[param(maximum = 2147483647)]
    pub cp_num: Option<u32>,
    /// Substring of the name, situation or actions (case and `<>` ignored).
    pub q: Option<String>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct CpCount {
    pub count: u64,
}

/// How many CPs the `GET /v1/cps` filters match.
#[utoipa::path(get, path = "/v1/cps/count", tag = "cps", params(CountQuery),
    responses(
        (status = 200, description = "The number of CPs matching", body = CpCount),
        (status = 422, description = "Bad filter", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn count_cps(
    State(state): State<AppState>,
    QueryParams(query): QueryParams<CountQuery>,
) -> ApiResult<Json<CpCount>> {
    let filter = pattern_filter(
        query.status,
        query.participant,
        query.round,
        query.cp_num,
        query.q,
    )?;
    let count = state.store.count_patterns(&filter).await?;
    Ok(Json(CpCount { count }))
}
