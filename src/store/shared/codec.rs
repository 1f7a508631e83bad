//! How values are spelled in storage: times as microseconds since the epoch, documents as
//! JSON text, and the normalised text a CP's substring search looks through.

use chrono::{DateTime, Utc};
use serde::Serialize;
use serde::de::DeserializeOwned;
use uuid::Uuid;

use crate::domain::{PatternContent, normalize};
use crate::store::{StoreError, StoreResult};

pub(crate) fn micros(t: DateTime<Utc>) -> i64 {
    t.timestamp_micros()
}

pub(crate) fn from_micros(us: i64) -> DateTime<Utc> {
    DateTime::from_timestamp_micros(us).unwrap_or_default()
}

pub(crate) fn to_json<T: Serialize>(value: &T) -> StoreResult<String> {
    Ok(serde_json::to_string(value)?)
}

/// A stored JSON document (a run, an activation) read back.
pub(crate) fn from_json<T: DeserializeOwned>(doc: &str) -> StoreResult<T> {
    serde_json::from_str(doc).map_err(|e| StoreError::caused("stored document unreadable", e))
}

/// An id as stored (a reference to another record, a tombstone's).
pub(crate) fn stored_id(raw: &str) -> StoreResult<Uuid> {
    Uuid::parse_str(raw).map_err(|e| StoreError::caused(format!("stored id {raw:?}"), e))
}

/// Text a substring search looks through: name, situation and actions, normalised.
pub(crate) fn search_text(content: &PatternContent) -> String {
    let mut parts: Vec<&str> = vec![content.name.as_str()];
    for condition in content.situation.iter().chain(&content.end_conditions) {
        parts.extend(
            [&condition.object, &condition.location, &condition.actor]
                .into_iter()
                .flatten()
                .map(|t| t.as_str()),
        );
    }
    for step in &content.steps {
        for action in [&step.human, &step.robot].into_iter().flatten() {
            parts.extend(
                [
                    &action.action,
                    &action.object,
                    &action.location,
                    &action.actor,
                ]
                .into_iter()
                .flatten()
                .map(|t| t.as_str()),
            );
        }
    }
    parts
        .iter()
        .map(|p| normalize(p))
        .collect::<Vec<_>>()
        .join(" | ")
}
