//! CP review and editing: create, list, read, patch, disable/enable, delete.

use axum::Json;
use axum::extract::{Extension, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};

use super::episodes::{catch_up, status_of_new_cp};
use super::error::{ApiError, ApiResult, ErrorBody};
use super::extract::{IfMatch, JsonBody, PathId, PatternBody, QueryParams};
use super::state::AppState;
use crate::auth::Principal;
use crate::domain::{Pattern, PatternInputShape, PatternPatch, Role, Status, Text, check_integer};
use crate::store::{Cursor, Page, PageRequest, PatternFilter, StoreError, page};

#[derive(Debug, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// `active`, `disabled` or `pending`.
    pub status: Option<Status>,
    pub participant: Option<String>,
    #[param(maximum = 2147483647)]
    pub round: Option<u32>,
    #[param(maximum = 2147483647)]
    pub cp_num: Option<u32>,
    /// Substring of the name, situation or actions (case and `<>` ignored).
    pub q: Option<String>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<String>,
    /// Page size, 1..=500 (default 50).
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<usize>,
}

/// Turns `cursor`/`limit` query values into a page request (422 when malformed).
pub fn page_request(cursor: Option<&str>, limit: Option<usize>) -> ApiResult<PageRequest> {
    let limit = limit.unwrap_or(page::DEFAULT_PAGE);
    if limit == 0 || limit > page::MAX_PAGE {
        return Err(ApiError::invalid(
            "limit",
            format!("must be 1..={}", page::MAX_PAGE),
        ));
    }
    // `?cursor=` is no cursor: the first page.
    let after = cursor
        .filter(|c| !c.is_empty())
        .map(Cursor::decode)
        .transpose()?;
    Ok(PageRequest { after, limit })
}

#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StatusChange {
    /// Why; kept on the CP and in the audit log.
    pub reason: Text,
}

fn not_found(e: StoreError) -> ApiError {
    match e {
        StoreError::NotFound => ApiError::NotFound("CP"),
        other => other.into(),
    }
}

fn with_etag(pattern: Pattern) -> (HeaderMap, Json<Pattern>) {
    let mut headers = HeaderMap::new();
    if let Ok(v) = HeaderValue::from_str(&format!("\"{}\"", pattern.version)) {
        headers.insert(header::ETAG, v);
    }
    (headers, Json(pattern))
}

/// Store a CP (either input shape).
#[utoipa::path(post, path = "/v1/cps", tag = "cps",
    request_body(content = PatternInputShape, content_type = "application/json"),
    responses(
        (status = 201, description = "Stored", body = Pattern),
        (status = 400, description = "Not JSON", body = ErrorBody),
        (status = 409, description = "cp_num already stored", body = ErrorBody),
        (status = 413, description = "Body over 1 MiB", body = ErrorBody),
        (status = 415, description = "Not application/json", body = ErrorBody),
        (status = 422, description = "Invalid CP; `field` names the culprit", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn create_cp(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PatternBody(content): PatternBody,
) -> ApiResult<(StatusCode, HeaderMap, Json<Pattern>)> {
    let pattern = state
        .store
        .create_pattern_as(
            content,
            None,
            status_of_new_cp(&state, &principal),
            &principal.actor(),
        )
        .await?;
    catch_up(&state).await;
    let (mut headers, body) = with_etag(pattern);
    if let Ok(v) = HeaderValue::from_str(&format!("/v1/cps/{}", body.id)) {
        headers.insert(header::LOCATION, v);
    }
    Ok((StatusCode::CREATED, headers, body))
}

/// List CPs, oldest first, with filters and cursor pagination.
#[utoipa::path(get, path = "/v1/cps", tag = "cps", params(ListQuery),
    responses(
        (status = 200, description = "A page of CPs", body = PatternPage),
        (status = 422, description = "Bad filter or cursor", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn list_cps(
    State(state): State<AppState>,
    QueryParams(query): QueryParams<ListQuery>,
) -> ApiResult<Json<PatternPage>> {
    let page = page_request(query.cursor.as_deref(), query.limit)?;
    let filter = pattern_filter(
        query.status,
        query.participant,
        query.round,
        query.cp_num,
        query.q,
    )?;
    Ok(Json(state.store.list_patterns(&filter, page).await?))
}

/// The filters `GET /v1/cps` and `GET /v1/cps/count` share, checked to the contract's range.
pub fn pattern_filter(
    status: Option<Status>,
    participant: Option<String>,
    round: Option<u32>,
    cp_num: Option<u32>,
    q: Option<String>,
) -> ApiResult<PatternFilter> {
    check_integer("round", round)?;
    check_integer("cp_num", cp_num)?;
    Ok(PatternFilter {
        status,
        participant,
        round,
        cp_num,
        episode_id: None,
        text: q.filter(|q| !q.trim().is_empty()),
    })
}

/// The listing's answer, by the name the OpenAPI document gives it.
type PatternPage = Page<Pattern>;

/// Read one CP; `ETag` carries its version. Robots read the CPs they can match (the
/// active ones): a match answer names CPs, and the robot fetches the bodies it lacks.
#[utoipa::path(get, path = "/v1/cps/{id}", tag = "cps", params(("id" = uuid::Uuid, Path)),
    responses(
        (status = 200, description = "The CP", body = Pattern),
        (status = 404, description = "No such CP (for a robot key: no such active CP)", body = ErrorBody),
        (status = 422, description = "Not a UUID", body = ErrorBody),
    ),
    security(("api_key" = ["robot"])))]
pub async fn get_cp(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
) -> ApiResult<(HeaderMap, Json<Pattern>)> {
    let pattern = state
        .store
        .get_pattern(id)
        .await?
        .filter(|p| principal.role >= Role::Operator || p.status == Status::Active)
        .ok_or(ApiError::NotFound("CP"))?;
    Ok(with_etag(pattern))
}

/// Change fields of a CP; needs `If-Match: <version>`.
#[utoipa::path(patch, path = "/v1/cps/{id}", tag = "cps",
    params(("id" = uuid::Uuid, Path), ("If-Match" = String, Header, description = "The version last read: `3`, `\"3\"` or `W/\"3\"`", pattern = r#"^(W/)?"?[0-9]{1,19}"?$"#)),
    request_body = PatternPatch,
    responses(
        (status = 200, description = "Updated", body = Pattern),
        (status = 404, description = "No such CP", body = ErrorBody),
        (status = 412, description = "Stale version", body = ErrorBody),
        (status = 422, description = "Invalid change", body = ErrorBody),
        (status = 428, description = "If-Match missing", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn patch_cp(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
    IfMatch(expected): IfMatch,
    JsonBody(patch): JsonBody<PatternPatch>,
) -> ApiResult<(HeaderMap, Json<Pattern>)> {
    let current = state
        .store
        .get_pattern(id)
        .await?
        .ok_or(ApiError::NotFound("CP"))?;
    // A patch that is wrong in itself is refused as such, whatever the version.
    if patch.is_empty() {
        return Err(ApiError::invalid("", "the patch changes nothing"));
    }
    let content = patch.apply(current.content)?;
    if current.version != expected {
        return Err(ApiError::VersionMismatch {
            expected,
            current: current.version,
        });
    }
    // The store checks the version again inside its transaction, so two racing
    // patches cannot both win.
    let updated = state
        .store
        .update_pattern(id, expected, content, &principal.actor())
        .await
        .map_err(not_found)?;
    catch_up(&state).await;
    Ok(with_etag(updated))
}

/// Disable a CP: robots stop getting it; it stays listed with the reason.
#[utoipa::path(post, path = "/v1/cps/{id}/disable", tag = "cps", params(("id" = uuid::Uuid, Path)),
    request_body = StatusChange,
    responses(
        (status = 200, description = "Disabled", body = Pattern),
        (status = 404, description = "No such CP", body = ErrorBody),
        (status = 422, description = "Reason missing", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn disable_cp(
    state: State<AppState>,
    principal: Extension<Principal>,
    id: PathId,
    body: JsonBody<StatusChange>,
) -> ApiResult<(HeaderMap, Json<Pattern>)> {
    set_status(state, principal, id, body, Status::Disabled).await
}

/// Enable a disabled CP again.
#[utoipa::path(post, path = "/v1/cps/{id}/enable", tag = "cps", params(("id" = uuid::Uuid, Path)),
    request_body = StatusChange,
    responses(
        (status = 200, description = "Enabled", body = Pattern),
        (status = 404, description = "No such CP", body = ErrorBody),
        (status = 422, description = "Reason missing", body = ErrorBody),
    ),
    security(("api_key" = ["operator"])))]
pub async fn enable_cp(
    state: State<AppState>,
    principal: Extension<Principal>,
    id: PathId,
    body: JsonBody<StatusChange>,
) -> ApiResult<(HeaderMap, Json<Pattern>)> {
    set_status(state, principal, id, body, Status::Active).await
}

async fn set_status(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
    JsonBody(change): JsonBody<StatusChange>,
    status: Status,
) -> ApiResult<(HeaderMap, Json<Pattern>)> {
    let pattern = state
        .store
        .set_status(id, status, change.reason.as_str(), &principal.actor())
        .await
        .map_err(not_found)?;
    catch_up(&state).await;
    Ok(with_etag(pattern))
}

/// Delete a CP for good (the audit log keeps that it existed).
#[utoipa::path(delete, path = "/v1/cps/{id}", tag = "cps", params(("id" = uuid::Uuid, Path)),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such CP", body = ErrorBody),
    ),
    security(("api_key" = ["admin"])))]
pub async fn delete_cp(
    State(state): State<AppState>,
    Extension(principal): Extension<Principal>,
    PathId(id): PathId,
) -> ApiResult<StatusCode> {
    state
        .store
        .delete_pattern(id, &principal.actor())
        .await
        .map_err(not_found)?;
    catch_up(&state).await;
    Ok(StatusCode::NO_CONTENT)
}
