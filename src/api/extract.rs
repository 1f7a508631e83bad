//! Extractors that answer bad input in the API's own error shape.

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::{StatusCode, header, request::Parts};
use serde::de::DeserializeOwned;
use uuid::Uuid;

use super::error::ApiError;
use crate::domain::PatternContent;
use crate::domain::{ValidationError, field_error, parse_pattern_json};

/// Largest request body accepted anywhere.
pub const BODY_LIMIT: usize = 1024 * 1024;

/// A JSON body of `T`: syntax errors are 400, a wrong type, unknown or missing field
/// is 422 naming the field. Read straight from the bytes, with no intermediate
/// `serde_json::Value`: the tick runs through this 20 times a second per robot.
pub struct JsonBody<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for JsonBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let bytes = json_bytes(req, state).await?;
        let mut de = serde_json::Deserializer::from_slice(&bytes);
        let value = match serde_path_to_error::deserialize::<_, T>(&mut de) {
            Ok(value) => value,
            // JSON has one number type: `3.0` is the integer 3 to JSON Schema and to
            // generated clients. Only a refused body pays for the detour through a `Value`,
            // and only one with an integral float is read again.
            Err(e) if matches!(e.inner().classify(), serde_json::error::Category::Data) => {
                let mut value: serde_json::Value = serde_json::from_slice(&bytes)
                    .map_err(|e| ApiError::MalformedBody(format!("body is not valid JSON: {e}")))?;
                if !integral_floats_as_integers(&mut value) {
                    return Err(body_error(&e));
                }
                return serde_path_to_error::deserialize(value)
                    .map(JsonBody)
                    .map_err(|e| {
                        ApiError::Invalid(field_error(&e.path().to_string(), e.inner().to_string()))
                    });
            }
            Err(e) => return Err(body_error(&e)),
        };
        de.end()
            .map_err(|e| ApiError::MalformedBody(format!("body is not valid JSON: {e}")))?;
        Ok(JsonBody(value))
    }
}

fn body_error(e: &serde_path_to_error::Error<serde_json::Error>) -> ApiError {
    if matches!(e.inner().classify(), serde_json::error::Category::Data) {
        ApiError::Invalid(field_error(&e.path().to_string(), e.inner().to_string()))
    } else {
        ApiError::MalformedBody(format!("body is not valid JSON: {}", e.inner()))
    }
}

/// Rewrites every number with no fractional part (`3.0`, `1e3`) as an integer, so integer
/// fields accept it; other numbers are left as they are. Whether any was rewritten.
fn integral_floats_as_integers(value: &mut serde_json::Value) -> bool {
    match value {
        serde_json::Value::Number(n) => {
            let Some(f) = n.as_f64().filter(|f| n.is_f64() && f.fract() == 0.0) else {
                return false;
            };
            // In range of u64/i64 only; larger floats stay floats and are refused as such.
            if (0.0..u64::MAX as f64).contains(&f) {
                *n = (f as u64).into();
            } else if (i64::MIN as f64..0.0).contains(&f) {
                *n = (f as i64).into();
            } else {
                return false;
            }
            true
        }
        serde_json::Value::Array(items) => items.iter_mut().fold(false, |changed, item| {
            integral_floats_as_integers(item) | changed
        }),
        serde_json::Value::Object(fields) => fields.values_mut().fold(false, |changed, item| {
            integral_floats_as_integers(item) | changed
        }),
        _ => false,
    }
}

/// A CP in either accepted input shape.
pub struct PatternBody(pub PatternContent);

impl<S: Send + Sync> FromRequest<S> for PatternBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let mut value = json_value(req, state).await?;
        integral_floats_as_integers(&mut value);
        parse_pattern_json(value)
            .map(PatternBody)
            .map_err(ApiError::Invalid)
    }
}

/// The raw bytes of a body of the given media type (e.g. `text/csv`).
pub async fn body_bytes<S: Send + Sync>(req: Request, state: &S) -> Result<Bytes, ApiError> {
    Bytes::from_request(req, state)
        .await
        .map_err(|rejection: BytesRejection| {
            if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
                ApiError::PayloadTooLarge(BODY_LIMIT)
            } else {
                ApiError::MalformedBody(rejection.body_text())
            }
        })
}

async fn json_value<S: Send + Sync>(
    req: Request,
    state: &S,
) -> Result<serde_json::Value, ApiError> {
    let bytes = json_bytes(req, state).await?;
    serde_json::from_slice(&bytes)
        .map_err(|e| ApiError::MalformedBody(format!("body is not valid JSON: {e}")))
}

/// The body, refused with 415 unless it is declared JSON.
async fn json_bytes<S: Send + Sync>(req: Request, state: &S) -> Result<Bytes, ApiError> {
    let is_json = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|mime| {
            let mime = mime.trim();
            mime.eq_ignore_ascii_case("application/json") || mime.ends_with("+json")
        });
    if !is_json {
        return Err(ApiError::UnsupportedMediaType);
    }
    body_bytes(req, state).await
}

/// A UUID path parameter, 422 naming `id` when malformed.
pub struct PathId(pub Uuid);

impl<S: Send + Sync> FromRequestParts<S> for PathId {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let axum::extract::Path(raw): axum::extract::Path<String> =
            axum::extract::Path::from_request_parts(parts, state)
                .await
                .map_err(|e| ApiError::invalid("id", e.body_text()))?;
        Uuid::parse_str(&raw).map(PathId).map_err(|_| {
            ApiError::Invalid(ValidationError::new("id", format!("not a UUID: {raw:?}")))
        })
    }
}

/// Query parameters of `T`, 422 naming the parameter when wrong.
pub struct QueryParams<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequestParts<S> for QueryParams<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let query = parts.uri.query().unwrap_or("");
        let deserializer =
            serde_urlencoded::Deserializer::new(form_urlencoded::parse(query.as_bytes()));
        serde_path_to_error::deserialize(deserializer)
            .map(QueryParams)
            .map_err(|e| {
                let path = e.path().to_string();
                let reason = e.into_inner().to_string();
                let field = reason
                    .strip_prefix("unknown field `")
                    .or_else(|| reason.strip_prefix("missing field `"))
                    .and_then(|rest| rest.split('`').next())
                    .map(str::to_owned)
                    .unwrap_or(if path == "." { String::new() } else { path });
                // Query strings are flat, so the field's name is the whole path.
                ApiError::invalid(field, reason)
            })
    }
}

/// The version in `If-Match` (`3` or `"3"`), required for updates.
pub struct IfMatch(pub u64);

impl<S: Send + Sync> FromRequestParts<S> for IfMatch {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        let raw = parts
            .headers
            .get(header::IF_MATCH)
            .ok_or(ApiError::PreconditionRequired)?
            .to_str()
            .map_err(|_| ApiError::invalid("If-Match", "must be a version number"))?;
        let trimmed = raw.trim().trim_start_matches("W/").trim_matches('"');
        trimmed.parse().map(IfMatch).map_err(|_| {
            ApiError::invalid(
                "If-Match",
                format!("must be a version number (got {raw:?})"),
            )
        })
    }
}
