//! Role checks as route layers: a router's routes all need one role, and unknown
//! paths stay 404 because `route_layer` runs only for matched routes.

use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::Response;

use super::error::ApiError;
use super::state::AppState;
use crate::auth::Principal;
use crate::domain::Role;

async fn authorize(
    state: &AppState,
    mut req: Request,
    next: Next,
    required: Role,
) -> Result<Response, ApiError> {
    let header = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok());
    let principal: Principal = state.auth.authenticate(header).await?;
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
