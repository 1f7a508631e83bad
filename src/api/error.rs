//! One error vocabulary for the HTTP API, mapped to a status and a stable `code`
//! in one place. Bodies of 5xx answers are opaque; their cause is logged.

use axum::Json;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

use crate::auth::AuthError;
use crate::domain::ValidationError;
use crate::store::{CursorError, StoreError};

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// The body is not JSON (or not the media type we read).
    #[error("{0}")]
    MalformedBody(String),
    #[error("request body must be application/json")]
    UnsupportedMediaType,
    /// A body of another media type than the route reads (e.g. `text/csv`).
    #[error("request body must be {0}")]
    MediaTypeExpected(&'static str),
    #[error("request body is larger than the limit of {0} bytes")]
    PayloadTooLarge(usize),
    /// Well-formed input that breaks a rule; names the field.
    #[error("{0}")]
    Invalid(ValidationError),
    #[error(transparent)]
    Auth(AuthError),
    #[error("this needs the {required} role; the key has {actual}")]
    Forbidden {
        required: &'static str,
        actual: &'static str,
    },
    /// The role would do, but this record is another key's.
    #[error("{0}")]
    NotPermitted(&'static str),
    #[error("{0} not found")]
    NotFound(&'static str),
    #[error("send If-Match with the version you last read")]
    PreconditionRequired,
    #[error("version {expected} is stale; the current version is {current}")]
    VersionMismatch { expected: u64, current: u64 },
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    Unavailable(String),
    #[error("internal error")]
    Internal(String),
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorDetail {
    /// Stable, machine-readable: `invalid_json`, `validation_failed`, `not_found`, ...
    pub code: &'static str,
    pub message: String,
    /// The JSON path of the offending field, when one is to blame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// Seconds a client should wait before retrying while the store is unreachable.
const RETRY_AFTER_SECS: &str = "5";

impl ApiError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid(ValidationError::new(field, reason))
    }

    fn status_and_code(&self) -> (StatusCode, &'static str) {
        match self {
            ApiError::MalformedBody(_) => (StatusCode::BAD_REQUEST, "invalid_json"),
            ApiError::UnsupportedMediaType | ApiError::MediaTypeExpected(_) => {
                (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type")
            }
            ApiError::PayloadTooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "payload_too_large"),
            ApiError::Invalid(_) => (StatusCode::UNPROCESSABLE_ENTITY, "validation_failed"),
            ApiError::Auth(AuthError::Missing) | ApiError::Auth(AuthError::Invalid) => {
                (StatusCode::UNAUTHORIZED, "unauthorized")
            }
            ApiError::Auth(AuthError::Store(_)) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            ApiError::Forbidden { .. } | ApiError::NotPermitted(_) => {
                (StatusCode::FORBIDDEN, "forbidden")
            }
            ApiError::NotFound(_) => (StatusCode::NOT_FOUND, "not_found"),
            ApiError::PreconditionRequired => {
                (StatusCode::PRECONDITION_REQUIRED, "if_match_required")
            }
            ApiError::VersionMismatch { .. } => {
                (StatusCode::PRECONDITION_FAILED, "version_mismatch")
            }
            ApiError::Conflict(_) => (StatusCode::CONFLICT, "conflict"),
            ApiError::Unavailable(_) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            ApiError::Internal(_) => (StatusCode::INTERNAL_SERVER_ERROR, "internal"),
        }
    }
}

impl From<ValidationError> for ApiError {
    fn from(e: ValidationError) -> Self {
        ApiError::Invalid(e)
    }
}

impl From<AuthError> for ApiError {
    fn from(e: AuthError) -> Self {
        match e {
            AuthError::Store(store) => store.into(),
            other => ApiError::Auth(other),
        }
    }
}

impl From<CursorError> for ApiError {
    fn from(e: CursorError) -> Self {
        ApiError::invalid("cursor", e.to_string())
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NotFound => ApiError::NotFound("resource"),
            StoreError::VersionConflict { expected, current } => {
                ApiError::VersionMismatch { expected, current }
            }
            StoreError::Conflict(message) => ApiError::Conflict(message),
            StoreError::Unavailable(message) => {
                ApiError::Unavailable(format!("the store is unreachable, retry later: {message}"))
            }
            StoreError::Internal(message) => ApiError::Internal(message),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, code) = self.status_and_code();
        let field = match &self {
            ApiError::Invalid(e) => Some(e.field.clone()),
            _ => None,
        };
        let message = match &self {
            ApiError::Internal(cause) => {
                // Never returned to the client: logged here, inside the request span.
                tracing::error!(error.message = %cause, "request failed");
                "internal error; see the server log for this request id".to_owned()
            }
            other => other.to_string(),
        };
        let body = ErrorBody {
            error: ErrorDetail {
                code,
                message,
                field,
            },
        };
        let mut response = (status, Json(body)).into_response();
        if status == StatusCode::SERVICE_UNAVAILABLE {
            response.headers_mut().insert(
                header::RETRY_AFTER,
                HeaderValue::from_static(RETRY_AFTER_SECS),
            );
        }
        response
    }
}

pub type ApiResult<T> = Result<T, ApiError>;
