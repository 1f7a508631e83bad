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
    #[error("this method is not allowed on this path")]
    MethodNotAllowed,
    /// A budget of [`super::limits::Limits`] is spent.
    #[error("{what}; retry in {retry_after} s")]
    TooManyRequests {
        what: &'static str,
        retry_after: u64,
    },
    /// The request took longer than `request_timeout_secs`.
    #[error(
        "the request did not finish within {0} s; a write it carried may or may not have been applied"
    )]
    TimedOut(u64),
    #[error("{0}")]
    Unavailable(String),
    /// A write whose answer was lost: the client should read before it retries.
    #[error("{0}")]
    OutcomeUnknown(String),
    #[error("internal error")]
    Internal(String),
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ErrorDetail {
    /// Stable, machine-readable: `invalid_json`, `validation_failed`, `not_found`, ...;
    /// `unavailable` (503: nothing was written, retry after `Retry-After`) and
    /// `outcome_unknown` (503: a write may or may not have been applied; read it back first).
    pub code: &'static str,
    pub message: String,
    /// The JSON path of the offending field, when one is to blame.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// Seconds a client should wait before retrying while the store is unreachable.
const RETRY_AFTER_SECS: u64 = 5;

impl ApiError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid(ValidationError::new(field, reason))
    }

    /// A budget error for `wait`, rounded up to whole seconds as `Retry-After` needs.
    pub fn too_many(what: &'static str, wait: std::time::Duration) -> Self {
        ApiError::TooManyRequests {
            what,
            retry_after: wait.as_secs() + u64::from(wait.subsec_nanos() > 0),
        }
    }

    /// Seconds for `Retry-After`, on the answers that tell a client to come back.
    fn retry_after(&self) -> Option<u64> {
        match self {
            ApiError::TooManyRequests { retry_after, .. } => Some((*retry_after).max(1)),
            _ if self.status_and_code().0 == StatusCode::SERVICE_UNAVAILABLE => {
                Some(RETRY_AFTER_SECS)
            }
            _ => None,
        }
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
            ApiError::MethodNotAllowed => (StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed"),
            ApiError::TooManyRequests { .. } => (StatusCode::TOO_MANY_REQUESTS, "rate_limited"),
            ApiError::TimedOut(_) => (StatusCode::SERVICE_UNAVAILABLE, "timeout"),
            ApiError::Unavailable(_) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable"),
            ApiError::OutcomeUnknown(_) => (StatusCode::SERVICE_UNAVAILABLE, "outcome_unknown"),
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
            StoreError::OutcomeUnknown(message) => ApiError::OutcomeUnknown(format!(
                "the store stopped answering after this write was sent, so it may or may not \
                 have been applied: read the resource back before you retry ({message})"
            )),
            e @ StoreError::Internal { .. } => ApiError::Internal(e.with_causes()),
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
            ApiError::Invalid(e) => format!("{}: {}", e.field, plain_reason(&e.reason))
                .trim_start_matches(": ")
                .to_owned(),
            other => other.to_string(),
        };
        let body = ErrorBody {
            error: ErrorDetail {
                code,
                message,
                field,
            },
        };
        let retry_after = self.retry_after();
        let mut response = (status, Json(body)).into_response();
        if let Some(secs) = retry_after {
            response
                .headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(secs));
        }
        response
    }
}

pub type ApiResult<T> = Result<T, ApiError>;

/// serde describes a mismatch in Rust's terms ("expected struct PatternInput", "untagged
/// enum ParticipantInput", "expected u32"); a client should read JSON's.
fn plain_reason(reason: &str) -> String {
    if reason.contains("untagged enum") {
        return "does not match any accepted form".to_owned();
    }
    const NAMED: [(&str, &str); 4] = [
        ("expected tuple struct ", "expected a list"),
        ("expected unit struct ", "expected null"),
        ("expected struct ", "expected an object"),
        ("expected enum ", "expected one of the accepted values"),
    ];
    const NUMBERS: [(&str, &str); 11] = [
        ("u8", "an integer from 0 to 255"),
        ("u16", "an integer from 0 to 65535"),
        ("u32", "an integer from 0 to 4294967295"),
        ("u64", "a non-negative integer"),
        ("usize", "a non-negative integer"),
        ("i8", "an integer"),
        ("i16", "an integer"),
        ("i32", "an integer"),
        ("i64", "an integer"),
        ("f32", "a number"),
        ("f64", "a number"),
    ];
    let is_ident = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == ':';
    let mut out = reason.to_owned();
    for (prefix, plain) in NAMED {
        while let Some(at) = out.find(prefix) {
            let rest = &out[at + prefix.len()..];
            let end = at + prefix.len() + rest.find(|c| !is_ident(c)).unwrap_or(rest.len());
            out.replace_range(at..end, plain);
        }
    }
    let mut plain = String::with_capacity(out.len());
    let mut rest = out.as_str();
    while let Some(at) = rest.find("expected ") {
        let (head, tail) = rest.split_at(at + "expected ".len());
        plain.push_str(head);
        let word_len = tail.find(|c| !is_ident(c)).unwrap_or(tail.len());
        let (word, after) = tail.split_at(word_len);
        match NUMBERS.iter().find(|(rust, _)| *rust == word) {
            Some((_, json)) => plain.push_str(json),
            None => plain.push_str(word),
        }
        rest = after;
    }
    plain.push_str(rest);
    plain
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_outage_is_a_503_with_retry_after_and_a_lost_write_says_to_check_first() {
        for (store, code) in [
            (StoreError::Unavailable("refused".into()), "unavailable"),
            (
                StoreError::OutcomeUnknown("reset".into()),
                "outcome_unknown",
            ),
        ] {
            let error = ApiError::from(store);
            assert_eq!(
                error.status_and_code(),
                (StatusCode::SERVICE_UNAVAILABLE, code)
            );
            let message = error.to_string();
            let response = error.into_response();
            assert_eq!(
                response.headers()[header::RETRY_AFTER],
                RETRY_AFTER_SECS.to_string().as_str()
            );
            if code == "outcome_unknown" {
                assert!(message.contains("read the resource back"), "{message}");
            }
        }
    }

    #[test]
    fn reasons_speak_json_not_rust() {
        for (serde, plain) in [
            (
                "data did not match any variant of untagged enum ParticipantInput",
                "does not match any accepted form",
            ),
            (
                "invalid type: integer `5`, expected struct PatternInput",
                "invalid type: integer `5`, expected an object",
            ),
            (
                "invalid value: integer `-1`, expected u32",
                "invalid value: integer `-1`, expected an integer from 0 to 4294967295",
            ),
            (
                "invalid type: string \"x\", expected f64 at line 1",
                "invalid type: string \"x\", expected a number at line 1",
            ),
            (
                "unknown variant `x`, expected one of `active`, `disabled`",
                "unknown variant `x`, expected one of `active`, `disabled`",
            ),
            ("expected a string", "expected a string"),
        ] {
            assert_eq!(plain_reason(serde), plain);
        }
    }
}
