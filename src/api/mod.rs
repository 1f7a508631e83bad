//! The HTTP API: one router per role, layered with request ids, tracing, metrics,
//! a body limit and a timeout.

pub mod admin;
pub(crate) mod auth;
pub mod cps;
pub mod episodes;
pub mod error;
pub mod extract;
pub mod health;
mod layers;
pub mod limits;
pub mod openapi;
pub mod preload;
pub mod rewards;
pub mod runs;
pub mod server;
pub mod state;
pub mod study;
pub mod ticks;

use std::time::{Duration, Instant};

use axum::Router;
use axum::extract::{DefaultBodyLimit, MatchedPath, Request};
use axum::http::HeaderName;
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::routing::{get, post};
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

use error::ApiError;
pub use state::AppState;

const REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

pub fn router(state: AppState) -> Router {
    let robot = Router::new()
        .route("/v1/cps", post(cps::create_cp))
        .route("/v1/cps/{id}", get(cps::get_cp))
        .route("/v1/episodes", post(episodes::open_episode))
        .route("/v1/episodes/{id}/match", post(ticks::episode_match))
        .route("/v1/match", post(ticks::stateless_match))
        .route("/v1/episodes/{id}/reward", post(rewards::report_reward))
        .route("/v1/episodes/{id}/cps", post(episodes::add_episode_cp))
        .route("/v1/episodes/{id}/outcome", post(episodes::report_outcome))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::require_robot,
        ));
    let operator = Router::new()
        .route("/v1/cps", get(cps::list_cps))
        .route("/v1/cps/{id}", axum::routing::patch(cps::patch_cp))
        .route("/v1/cps/{id}/disable", post(cps::disable_cp))
        .route("/v1/cps/{id}/enable", post(cps::enable_cp))
        .route("/v1/audit", get(admin::list_audit))
        .route(
            "/v1/preload",
            get(preload::get_preload).put(preload::put_preload),
        )
        .route("/v1/study/rounds", get(study::study_rounds))
        .route("/v1/cps/{id}/similar", get(runs::similar_cps))
        .route(
            "/v1/training-runs",
            get(runs::list_runs).post(runs::create_run),
        )
        .route("/v1/training-runs/{id}", get(runs::get_run))
        .route("/v1/training-runs/{id}/plots/{name}", get(runs::get_plot))
        .route("/v1/training-runs/{id}/cancel", post(runs::cancel_run))
        .route("/v1/training-runs/{id}/activate", post(runs::activate_run))
        .route("/v1/training-runs/{id}/reject", post(runs::reject_run))
        .route("/v1/selection", get(runs::get_selection))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::require_operator,
        ));
    let admin = Router::new()
        .route("/v1/cps/{id}", axum::routing::delete(cps::delete_cp))
        .route("/v1/keys", get(admin::list_keys).post(admin::create_key))
        .route("/v1/keys/{id}", axum::routing::delete(admin::revoke_key))
        .route("/v1/import", post(admin::import))
        .route("/v1/import-outcomes", post(study::import_outcomes))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::require_admin,
        ));
    let open = Router::new()
        .route("/health", get(health::health))
        .route("/ready", get(health::ready))
        .route("/metrics", get(health::metrics));

    let timeout = Duration::from_secs(state.settings.request_timeout_secs);
    let cors = layers::cors(&state.settings.cors);
    let router = Router::new()
        .merge(robot)
        .merge(operator)
        .merge(admin)
        .merge(open)
        .merge(crate::console::router(state.clone()))
        .fallback(|| async { ApiError::NotFound("route") })
        .method_not_allowed_fallback(|| async { ApiError::MethodNotAllowed })
        .with_state(state)
        .layer(DefaultBodyLimit::max(extract::BODY_LIMIT))
        .layer(middleware::from_fn(record_metrics))
        .layer(middleware::from_fn_with_state(timeout, layers::time_limit));
    let router = match cors {
        Some(cors) => router.layer(cors),
        None => router,
    };
    let router = router
        .layer(PropagateRequestIdLayer::new(REQUEST_ID))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request| {
            let request_id = req.headers().get(&REQUEST_ID).and_then(|v| v.to_str().ok()).unwrap_or("-");
            let path = req.extensions().get::<MatchedPath>().map_or(req.uri().path(), MatchedPath::as_str);
            tracing::info_span!("request", request_id, method = %req.method(), path, key = tracing::field::Empty)
        }))
        .layer(SetRequestIdLayer::new(REQUEST_ID, MakeRequestUuid))
        .layer(middleware::from_fn(layers::cap_request_id))
        .layer(middleware::from_fn(layers::security_headers));
    // Around the finished router, not inside it: see `answer_options`.
    Router::new()
        .fallback_service(router.clone())
        .layer(middleware::from_fn_with_state(
            router,
            layers::answer_options,
        ))
}

/// Request counts and latencies by route and status, for `/metrics`.
async fn record_metrics(req: Request, next: Next) -> Response {
    let started = Instant::now();
    let path = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "unmatched".to_owned(), |p| p.as_str().to_owned());
    let method = req.method().to_string();
    let response = next.run(req).await;
    let status = response.status().as_u16().to_string();
    let labels = [("method", method), ("path", path), ("status", status)];
    metrics::counter!("cpmem_http_requests_total", &labels).increment(1);
    metrics::histogram!("cpmem_http_request_duration_seconds", &labels)
        .record(started.elapsed().as_secs_f64());
    response
}
