//! The audit log, API keys and the study import.

use axum::Json;
use axum::extract::{Extension, Request, State};
use axum::http::StatusCode;
use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::cps::page_request;
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{JsonBody, PathId, QueryParams, body_bytes};
use super::state::AppState;
use crate::auth::{self, Principal};
use crate::domain::{ApiKey, AuditAction, AuditEntry, Role, Text};
use crate::importer::{self, ImportSummary};
use crate::store::{AuditFilter, Page, StoreError};

#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct AuditQuery {
    /// Only entries about this target (e.g. a CP id).
    pub target: Option<String>,
    /// Only this action, e.g. `cp.disable`.
    pub action: Option<String>,
    /// Only what this key (by name) did.
    pub actor: Option<String>,
    /// Entries at or after this instant (RFC 3339).
    pub from: Option<DateTime<Utc>>,
    /// Entries before this instant (RFC 3339); after `from`.
    pub to: Option<DateTime<Utc>>,
    pub cursor: Option<String>,
    /// Page size, 1..=500 (default 50).
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<usize>,
}

/// The audit listing's answer, by the name the OpenAPI document gives it.
type AuditEntryPage = Page<AuditEntry>;

/// Who changed what and when, newest first.
#[utoipa::path(get, path = "/v1/audit", tag = "admin", params(AuditQuery),
    responses(
        (status = 200, description = "A page of audit entries", body = AuditEntryPage),
        (status = 422, description = "Bad cursor, limit or time; `field` names it", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn list_audit(
    State(state): State<AppState>,
    QueryParams(query): QueryParams<AuditQuery>,
) -> ApiResult<Json<AuditEntryPage>> {
    let page = page_request(query.cursor.as_deref(), query.limit)?;
    if let (Some(from), Some(to)) = (query.from, query.to)
        && from >= to
    {
        return Err(ApiError::invalid("to", "must be after from"));
    }
    let action = match query.action.as_deref().map(AuditAction::parse) {
        None => None,
        Some(Some(action)) => Some(action),
        // No entry was ever recorded under an action that does not exist.
        Some(None) => {
            return Ok(Json(Page {
                items: Vec::new(),
                next_cursor: None,
            }));
        }
    };
    let filter = AuditFilter {
        target: query.target,
        action,
        actor: query.actor,
        from: query.from,
        to: query.to,
    };
    Ok(Json(state.store.list_audit(&filter, page).await?))
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewKey {
    pub name: Text,
    pub role: Role,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct CreatedKey {
    pub key: ApiKey,
    /// The secret, shown this once; only its hash is stored.
    pub secret: String,
}

/// Create an API key.
#[utoipa::path(post, path = "/v1/keys", tag = "admin", request_body = NewKey,
    responses(
        (status = 201, description = "Created; the secret is in the body only now", body = CreatedKey),
        (status = 422, description = "Bad name or role", body = ErrorBody),
    ),
    security(("api_key" = ["admin"])))]
pub async fn create_key(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    JsonBody(new): JsonBody<NewKey>,
) -> ApiResult<(StatusCode, Json<CreatedKey>)> {
    let (key, secret) = auth::create_key(
        state.store.as_ref(),
        new.name.as_str(),
        new.role,
        &principal.actor(),
    )
    .await?;
    Ok((StatusCode::CREATED, Json(CreatedKey { key, secret })))
}

/// List API keys (never their secrets).
#[utoipa::path(get, path = "/v1/keys", tag = "admin",
    responses((status = 200, description = "All keys, revoked ones included", body = Vec<ApiKey>)),
    security(("api_key" = ["admin"])))]
pub async fn list_keys(State(state): State<AppState>) -> ApiResult<Json<Vec<ApiKey>>> {
    Ok(Json(state.store.list_keys().await?))
}

/// Revoke an API key. The last live admin key cannot be revoked.
#[utoipa::path(delete, path = "/v1/keys/{id}", tag = "admin", params(("id" = uuid::Uuid, Path)),
    responses(
        (status = 200, description = "Revoked", body = ApiKey),
        (status = 404, description = "No live key with this id", body = ErrorBody),
        (status = 409, description = "The last live admin key: create another admin key first", body = ErrorBody),
    ),
    security(("api_key" = ["admin"])))]
pub async fn revoke_key(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
) -> ApiResult<Json<ApiKey>> {
    let key = state
        .store
        .revoke_key(id, &principal.actor())
        .await
        .map_err(|e| match e {
            StoreError::NotFound => ApiError::NotFound("key"),
            other => other.into(),
        })?;
    state.auth.forget_all();
    Ok(Json(key))
}

/// Import CPs in the study format (`raw-data.json`: a JSON list). Idempotent by
/// `cp_num`; CPs that cannot be used (no situation, ...) are skipped and named.
#[utoipa::path(post, path = "/v1/import", tag = "admin",
    request_body(content = Vec<crate::domain::StudyPattern>, content_type = "application/json"),
    responses(
        (status = 200, description = "What was imported and skipped", body = ImportSummary),
        (status = 400, description = "Not JSON", body = ErrorBody),
        (status = 422, description = "Not a list of CPs", body = ErrorBody),
    ),
    security(("api_key" = ["admin"])))]
pub async fn import(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    req: Request,
) -> ApiResult<Json<ImportSummary>> {
    let bytes = body_bytes(req, &state).await?;
    let parsed = importer::parse_study(&bytes).map_err(|e| match e {
        importer::ImportError::NotJson(message) => ApiError::MalformedBody(message),
        importer::ImportError::NotAList => ApiError::invalid("", "expected a JSON list of CPs"),
    })?;
    let summary =
        importer::store_parsed(state.store.as_ref(), parsed, &principal.actor(), |_| {}).await?;
    super::episodes::catch_up(&state).await;
    Ok(Json(summary))
}
