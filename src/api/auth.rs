//! Role checks as route layers: a router's routes all need one role, and unknown
//! paths stay 404 because `route_layer` runs only for matched routes.

use std::net::{IpAddr, SocketAddr};

use axum::extract::{ConnectInfo, Request, State};
use axum::http::{Extensions, HeaderMap, header};
use axum::middleware::Next;
use axum::response::Response;

use super::error::ApiError;
use super::state::AppState;
use crate::auth::{AuthError, Principal};
use crate::domain::Role;

/// The key's principal. A client address that sent too many wrong keys gets 429 before
/// its next key is looked up in the store, unless that key was verified moments ago (so a
/// robot behind the same address as a misbehaving client keeps being served).
pub async fn authenticate(
    state: &AppState,
    headers: &HeaderMap,
    peer: Option<IpAddr>,
) -> Result<Principal, ApiError> {
    let Some(header) = headers.get(header::AUTHORIZATION) else {
        // Refusing a missing key costs nothing: never counted, never limited.
        return Err(AuthError::Missing.into());
    };
    let header = header.to_str().ok();
    if let Some(ip) = peer
        && let Err(wait) = state.limits.auth_allowed(ip)
    {
        return state
            .auth
            .recently_verified(header)
            .ok_or_else(|| ApiError::too_many(WRONG_KEYS, wait));
    }
    match state.auth.authenticate(header).await {
        Err(AuthError::Invalid) => {
            if let Some(ip) = peer
                && let Err(wait) = state.limits.auth_failed(ip)
            {
                return Err(ApiError::too_many(WRONG_KEYS, wait));
            }
            Err(AuthError::Invalid.into())
        }
        other => Ok(other?),
    }
}

const WRONG_KEYS: &str = "too many wrong API keys from this address";

/// The client's address, as the accept loop recorded it.
pub fn peer_ip(extensions: &Extensions) -> Option<IpAddr> {
    extensions
        .get::<ConnectInfo<SocketAddr>>()
        .map(|ConnectInfo(addr)| addr.ip())
}

async fn authorize(
    state: &AppState,
    mut req: Request,
    next: Next,
    required: Role,
) -> Result<Response, ApiError> {
    let peer = peer_ip(req.extensions());
    let principal = authenticate(state, req.headers(), peer).await?;
    state
        .limits
        .take_request(principal.key_id, principal.role)
        .map_err(|wait| ApiError::too_many("this API key is over its request budget", wait))?;
    if !principal.role.allows(required) {
        return Err(ApiError::Forbidden {
            required: required.as_str(),
            actual: principal.role.as_str(),
        });
    }
    tracing::Span::current().record("key", principal.name.as_str());
    req.extensions_mut().insert(principal);
    Ok(next.run(req).await)
}

pub async fn require_robot(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    authorize(&state, req, next, Role::Robot).await
}

pub async fn require_operator(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    authorize(&state, req, next, Role::Operator).await
}

pub async fn require_admin(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    authorize(&state, req, next, Role::Admin).await
}
