//! What every request and answer passes through, whatever the route: the request id,
//! the time limit, CORS and `OPTIONS`, and the headers every answer carries.

use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use tower::ServiceExt;
use tower_http::cors::{AllowOrigin, CorsLayer};

use super::REQUEST_ID;
use super::error::ApiError;
use crate::config::CorsSettings;

/// Longest `x-request-id` kept from a client; a longer one is cut to this.
pub const MAX_REQUEST_ID: usize = 128;

/// Keeps a client's `x-request-id` only if it is printable, and at most
/// [`MAX_REQUEST_ID`] long; otherwise the id layer makes a fresh one.
pub async fn cap_request_id(mut req: Request, next: Next) -> Response {
    if let Some(value) = req.headers().get(&REQUEST_ID) {
        let printable = value.as_bytes().iter().all(|b| b.is_ascii_graphic());
        let capped = (printable && !value.is_empty())
            .then(|| HeaderValue::from_bytes(&value.as_bytes()[..value.len().min(MAX_REQUEST_ID)]))
            .and_then(Result::ok);
        match capped {
            Some(v) => {
                req.headers_mut().insert(&REQUEST_ID, v);
            }
            None => {
                req.headers_mut().remove(&REQUEST_ID);
            }
        }
    }
    next.run(req).await
}

/// Answers a request that takes longer than the limit with a 503 in the API's error
/// shape (and `Retry-After`), as every other error.
pub async fn time_limit(State(limit): State<Duration>, req: Request, next: Next) -> Response {
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(response) => response,
        Err(_) => ApiError::TimedOut(limit.as_secs()).into_response(),
    }
}

/// `OPTIONS` on a route answers 204 with the methods it takes; a CORS preflight, when
/// CORS is on, is the CORS layer's to answer first. Layered around the whole `router`:
/// the router adds `Allow` to a 405 outside its own layers, and not for OPTIONS.
pub async fn answer_options(State(router): State<Router>, req: Request, next: Next) -> Response {
    if req.method() != Method::OPTIONS {
        return next.run(req).await;
    }
    let uri = req.uri().clone();
    let response = next.run(req).await;
    if response.status() != StatusCode::METHOD_NOT_ALLOWED {
        return response;
    }
    // Ask again with a method no route takes: that 405 lists the route's methods, and no
    // handler runs.
    let mut probe = Request::new(Body::empty());
    *probe.method_mut() = Method::TRACE;
    *probe.uri_mut() = uri;
    let Ok(probed) = router.oneshot(probe).await;
    let mut allow = probed
        .headers()
        .get(header::ALLOW)
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_owned();
    allow.push_str(if allow.is_empty() {
        "OPTIONS"
    } else {
        ",OPTIONS"
    });
    // The 405's headers (request id, nosniff) stay; its error body goes.
    let (mut parts, _) = response.into_parts();
    parts.status = StatusCode::NO_CONTENT;
    parts.headers.remove(header::CONTENT_TYPE);
    parts.headers.remove(header::CONTENT_LENGTH);
    if let Ok(v) = HeaderValue::from_str(&allow) {
        parts.headers.insert(header::ALLOW, v);
    }
    Response::from_parts(parts, Body::empty())
}

/// Every answer: browsers must not guess a type other than the one declared.
pub async fn security_headers(req: Request, next: Next) -> Response {
    let mut response = next.run(req).await;
    response.headers_mut().insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    response
}

/// The CORS layer for the configured origins; `None` when CORS is off.
pub fn cors(settings: &CorsSettings) -> Option<CorsLayer> {
    if settings.allowed_origins.is_empty() {
        return None;
    }
    let origin = if settings.allowed_origins.iter().any(|o| o == "*") {
        AllowOrigin::any()
    } else {
        AllowOrigin::list(
            settings
                .allowed_origins
                .iter()
                .filter_map(|o| HeaderValue::from_str(o).ok()),
        )
    };
    Some(
        CorsLayer::new()
            .allow_origin(origin)
            .allow_methods([
                Method::GET,
                Method::POST,
                Method::PUT,
                Method::PATCH,
                Method::DELETE,
            ])
            .allow_headers([
                header::AUTHORIZATION,
                header::CONTENT_TYPE,
                header::IF_MATCH,
                REQUEST_ID,
            ])
            .expose_headers([
                header::ETAG,
                header::LOCATION,
                header::RETRY_AFTER,
                REQUEST_ID,
            ])
            .max_age(Duration::from_secs(settings.max_age_secs)),
    )
}
