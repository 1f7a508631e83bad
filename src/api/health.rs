//! Liveness, readiness and metrics: unauthenticated, for orchestrators and scrapers.

use std::time::Duration;

use axum::Json;
use axum::extract::{Request, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiResult, ErrorBody};
use super::state::AppState;
use crate::config::MetricsAccess;
use crate::domain::Role;

#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok`, `ready` or `unavailable`.
    pub status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub store: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// Readiness gives the store this long to answer.
const READY_TIMEOUT: Duration = Duration::from_secs(2);

/// The process is up.
#[utoipa::path(get, path = "/health", tag = "health",
    responses((status = 200, description = "Alive", body = Health)))]
pub async fn health() -> Json<Health> {
    Json(Health {
        status: "ok",
        store: None,
        reason: None,
    })
}

/// The store answers; a load balancer should send traffic here only then. Why it does
/// not is said in full to an operator's key; anonymous callers read `unreachable`.
#[utoipa::path(get, path = "/ready", tag = "health",
    responses(
        (status = 200, description = "Ready", body = Health),
        (status = 503, description = "The store does not answer", body = Health),
    ))]
pub async fn ready(State(state): State<AppState>, req: Request) -> (StatusCode, Json<Health>) {
    let backend = state.store.backend();
    let outcome = tokio::time::timeout(READY_TIMEOUT, state.store.ping()).await;
    let detail = match outcome {
        Ok(Ok(())) => {
            return (
                StatusCode::OK,
                Json(Health {
                    status: "ready",
                    store: Some(backend),
                    reason: None,
                }),
            );
        }
        Ok(Err(e)) => e.to_string(),
        Err(_) => format!("no answer within {READY_TIMEOUT:?}"),
    };
    tracing::warn!(error.message = %detail, "not ready: the store does not answer");
    // The detail can name hosts, ports and OS errors: only for operators.
    let (parts, _) = req.into_parts();
    let peer = super::auth::peer_ip(&parts.extensions);
    let operator = parts.headers.contains_key(header::AUTHORIZATION)
        && super::auth::authenticate(&state, &parts.headers, peer)
            .await
            .is_ok_and(|p| p.role.allows(Role::Operator));
    let reason = if operator {
        detail
    } else {
        "unreachable".to_owned()
    };
    (
        StatusCode::SERVICE_UNAVAILABLE,
        Json(Health {
            status: "unavailable",
            store: Some(backend),
            reason: Some(reason),
        }),
    )
}

/// Prometheus text exposition. Open to loopback clients by default; others need a key
/// of any role (setting `metrics.access`).
#[utoipa::path(get, path = "/metrics", tag = "health",
    responses(
        (status = 200, description = "Metrics", content_type = "text/plain", body = String),
        (status = 401, description = "A key is needed from this address", body = ErrorBody),
    ))]
pub async fn metrics(State(state): State<AppState>, req: Request) -> ApiResult<Response> {
    let (parts, _) = req.into_parts();
    let peer = super::auth::peer_ip(&parts.extensions);
    let from_loopback = peer.is_some_and(|ip| ip.is_loopback());
    let open = match state.settings.metrics.access {
        MetricsAccess::Open => true,
        MetricsAccess::Loopback => from_loopback,
        MetricsAccess::Key => false,
    };
    if !open {
        super::auth::authenticate(&state, &parts.headers, peer).await?;
    }
    Ok((
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        state.metrics.render(),
    )
        .into_response())
}
