//! The flat shapes records are stored in, and the one decoder of each. The embedded store
//! fills a row from its columns, the JanusGraph store deserializes it from a script's answer
//! (its property names are the serde names); both then decode it here.

use serde::{Deserialize, Serialize};
use uuid::Uuid;

use super::codec::{from_micros, micros};
use crate::domain::{
    ApiKey, AuditAction, AuditEntry, Episode, EpisodeOutcome, Pattern, PreloadSource, Role, Status,
};
use crate::store::{StoreError, StoreResult};

/// A stored value that does not make a valid record: what it is, which one, and which field.
fn corrupt(record: &'static str, id: &str) -> impl Fn(&str) -> StoreError {
    move |what| StoreError::internal(format!("{record} {id}: bad {what}"))
}

fn parse_id(raw: Option<&str>, bad: impl FnOnce() -> StoreError) -> StoreResult<Option<Uuid>> {
    raw.map(Uuid::parse_str).transpose().map_err(|_| bad())
}

/// A CP: its identity and status beside its content as JSON text.
#[derive(Debug, Deserialize)]
pub(crate) struct PatternRow {
    #[serde(rename = "cp_id")]
    pub id: String,
    pub status: String,
    pub status_reason: Option<String>,
    pub version: i64,
    pub created_us: i64,
    pub updated_us: i64,
    pub episode_id: Option<String>,
    pub content: String,
    /// Only the change feed and the backup read it.
    #[serde(default)]
    pub change_seq: Option<u64>,
}

impl PatternRow {
    pub(crate) fn decode(self) -> StoreResult<Pattern> {
        let corrupt = corrupt("stored CP", &self.id);
        Ok(Pattern {
            id: Uuid::parse_str(&self.id).map_err(|_| corrupt("id"))?,
            status: Status::parse(&self.status).ok_or_else(|| corrupt("status"))?,
            status_reason: self.status_reason,
            version: u64::try_from(self.version).map_err(|_| corrupt("version"))?,
            created_at: from_micros(self.created_us),
            updated_at: from_micros(self.updated_us),
            episode_id: parse_id(self.episode_id.as_deref(), || corrupt("episode id"))?,
            content: serde_json::from_str(&self.content).map_err(|_| corrupt("content"))?,
        })
    }
}

/// An audit entry, its detail as JSON text.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct AuditRow {
    #[serde(rename = "audit_id")]
    pub id: String,
    pub at_us: i64,
    pub actor: String,
    pub role: String,
    pub action: String,
    pub target: String,
    pub before_version: Option<u64>,
    pub after_version: Option<u64>,
    pub detail: String,
}

impl AuditRow {
    pub(crate) fn encode(entry: &AuditEntry) -> Self {
        Self {
            id: entry.id.to_string(),
            at_us: micros(entry.at),
            actor: entry.actor.clone(),
            role: entry.role.as_str().to_owned(),
            action: entry.action.as_str().to_owned(),
            target: entry.target.clone(),
            before_version: entry.before_version,
            after_version: entry.after_version,
            detail: entry.detail.to_string(),
        }
    }

    pub(crate) fn decode(self) -> StoreResult<AuditEntry> {
        let corrupt = corrupt("audit entry", &self.id);
        Ok(AuditEntry {
            id: Uuid::parse_str(&self.id).map_err(|_| corrupt("id"))?,
            at: from_micros(self.at_us),
            actor: self.actor,
            role: Role::parse(&self.role).ok_or_else(|| corrupt("role"))?,
            action: AuditAction::parse(&self.action).ok_or_else(|| corrupt("action"))?,
            target: self.target,
            before_version: self.before_version,
            after_version: self.after_version,
            detail: serde_json::from_str(&self.detail).map_err(|_| corrupt("detail"))?,
        })
    }
}

/// An API key without its secret's hash.
#[derive(Debug, Deserialize)]
pub(crate) struct KeyRow {
    #[serde(rename = "key_id")]
    pub id: String,
    pub name: String,
    pub role: String,
    pub prefix: String,
    pub created_us: i64,
    pub revoked_us: Option<i64>,
}

impl KeyRow {
    pub(crate) fn decode(self) -> StoreResult<ApiKey> {
        let corrupt = corrupt("API key", &self.id);
        Ok(ApiKey {
            id: Uuid::parse_str(&self.id).map_err(|_| corrupt("id"))?,
            name: self.name,
            role: Role::parse(&self.role).ok_or_else(|| corrupt("role"))?,
            prefix: self.prefix,
            created_at: from_micros(self.created_us),
            revoked_at: self.revoked_us.map(from_micros),
        })
    }
}

/// An episode: its preload as a JSON list, its outcome as columns.
#[derive(Debug, Deserialize)]
pub(crate) struct EpisodeRow {
    #[serde(rename = "episode_id")]
    pub id: String,
    pub participant: String,
    pub round: i64,
    pub condition: Option<String>,
    pub source: String,
    pub preload: String,
    pub preload_source: String,
    pub selection_id: Option<String>,
    pub created_us: i64,
    pub has_outcome: Option<bool>,
    pub outcome_us: Option<i64>,
    pub time_elapsed: Option<i64>,
    pub remaining_rocks: Option<i64>,
    pub victim_harm: Option<i64>,
    pub success: Option<bool>,
    #[serde(default)]
    pub opened_by: Option<String>,
}

impl EpisodeRow {
    pub(crate) fn decode(self) -> StoreResult<Episode> {
        let corrupt = corrupt("stored episode", &self.id);
        let number = |v: Option<i64>| v.and_then(|v| u32::try_from(v).ok());
        let outcome = EpisodeOutcome {
            time_elapsed: number(self.time_elapsed),
            remaining_rocks: number(self.remaining_rocks),
            victim_harm: number(self.victim_harm),
            success: self.success,
        };
        Ok(Episode {
            id: Uuid::parse_str(&self.id).map_err(|_| corrupt("id"))?,
            participant: self.participant,
            round: u32::try_from(self.round).map_err(|_| corrupt("round"))?,
            condition: self.condition,
            source: self.source,
            preload: serde_json::from_str(&self.preload).map_err(|_| corrupt("preload"))?,
            preload_source: PreloadSource::parse(&self.preload_source)
                .ok_or_else(|| corrupt("preload_source"))?,
            selection_id: parse_id(self.selection_id.as_deref(), || corrupt("selection"))?,
            created_at: from_micros(self.created_us),
            outcome: self.has_outcome.unwrap_or(false).then_some(outcome),
            outcome_at: self.outcome_us.map(from_micros),
            opened_by: parse_id(self.opened_by.as_deref(), || corrupt("opened_by"))?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row() -> PatternRow {
        PatternRow {
            id: Uuid::nil().to_string(),
            status: "active".into(),
            status_reason: None,
            version: 2,
            created_us: 1_714_736_483_000_000,
            updated_us: 1_714_736_483_000_001,
            episode_id: None,
            content: r#"{"name":"n","situation":[],"steps":[]}"#.into(),
            change_seq: None,
        }
    }

    #[test]
    fn a_stored_value_that_does_not_decode_names_the_record_and_the_field() {
        let bad = PatternRow {
            status: "asleep".into(),
            ..row()
        };
        let err = bad.decode().unwrap_err();
        assert_eq!(
            err.to_string(),
            format!("store failure: stored CP {}: bad status", Uuid::nil())
        );
        let negative = PatternRow {
            version: -1,
            ..row()
        };
        assert!(
            negative
                .decode()
                .unwrap_err()
                .to_string()
                .ends_with("bad version")
        );
    }

    #[test]
    fn an_audit_entry_reads_back_as_it_was_encoded() {
        let entry = AuditEntry::new(
            from_micros(1_714_736_483_123_456),
            &crate::domain::Actor::cli(),
            AuditAction::CpDisable,
            "cp-1",
        )
        .versions(Some(1), Some(2))
        .detail(serde_json::json!({ "reason": "r" }));
        assert_eq!(AuditRow::encode(&entry).decode().unwrap(), entry);
        let unknown = AuditRow {
            action: "cp.frobnicate".into(),
            ..AuditRow::encode(&entry)
        };
        assert!(
            unknown
                .decode()
                .unwrap_err()
                .to_string()
                .ends_with("bad action")
        );
    }
}
