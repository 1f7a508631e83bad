//! The audit log's record: who did what to which target, and when.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::{Actor, Role, Status};

/// Everything the log records. The dotted spelling (`cp.disable`) is the stored and the JSON
/// one; [`AuditAction::as_str`] is the only place it is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AuditAction {
    CpCreate,
    CpUpdate,
    CpEnable,
    CpDisable,
    CpPend,
    CpDelete,
    CpOutcome,
    EpisodeOpen,
    EpisodeOutcome,
    PreloadPin,
    StudyImportOutcomes,
    KeyCreate,
    KeyRevoke,
    RunRequest,
    RunReject,
    SelectionActivate,
}

impl AuditAction {
    pub const ALL: [AuditAction; 16] = [
        Self::CpCreate,
        Self::CpUpdate,
        Self::CpEnable,
        Self::CpDisable,
        Self::CpPend,
        Self::CpDelete,
        Self::CpOutcome,
        Self::EpisodeOpen,
        Self::EpisodeOutcome,
        Self::PreloadPin,
        Self::StudyImportOutcomes,
        Self::KeyCreate,
        Self::KeyRevoke,
        Self::RunRequest,
        Self::RunReject,
        Self::SelectionActivate,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::CpCreate => "cp.create",
            Self::CpUpdate => "cp.update",
            Self::CpEnable => "cp.enable",
            Self::CpDisable => "cp.disable",
            Self::CpPend => "cp.pend",
            Self::CpDelete => "cp.delete",
            Self::CpOutcome => "cp.outcome",
            Self::EpisodeOpen => "episode.open",
            Self::EpisodeOutcome => "episode.outcome",
            Self::PreloadPin => "preload.pin",
            Self::StudyImportOutcomes => "study.import_outcomes",
            Self::KeyCreate => "key.create",
            Self::KeyRevoke => "key.revoke",
            Self::RunRequest => "run.request",
            Self::RunReject => "run.reject",
            Self::SelectionActivate => "selection.activate",
        }
    }

    pub fn parse(raw: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.as_str() == raw)
    }

    /// What setting a CP to `status` is recorded as.
    pub fn for_status(status: Status) -> Self {
        match status {
            Status::Active => Self::CpEnable,
            Status::Disabled => Self::CpDisable,
            Status::Pending => Self::CpPend,
        }
    }
}

impl std::fmt::Display for AuditAction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for AuditAction {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for AuditAction {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = String::deserialize(d)?;
        Self::parse(&raw)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown audit action {raw:?}")))
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AuditEntry {
    pub id: Uuid,
    pub at: DateTime<Utc>,
    pub actor: String,
    pub role: Role,
    /// What was done, e.g. `cp.create`, `cp.disable`, `key.revoke`.
    #[schema(value_type = String)]
    pub action: AuditAction,
    /// What it was done to (a CP id, a key id, ...).
    pub target: String,
    pub before_version: Option<u64>,
    pub after_version: Option<u64>,
    /// Action-specific facts, e.g. a disable reason.
    #[schema(value_type = Object)]
    pub detail: serde_json::Value,
}

impl AuditEntry {
    pub fn new(
        at: DateTime<Utc>,
        actor: &Actor,
        action: AuditAction,
        target: impl Into<String>,
    ) -> Self {
        Self {
            id: Uuid::new_v4(),
            at,
            actor: actor.name.clone(),
            role: actor.role,
            action,
            target: target.into(),
            before_version: None,
            after_version: None,
            detail: serde_json::Value::Null,
        }
    }

    pub fn versions(mut self, before: Option<u64>, after: Option<u64>) -> Self {
        self.before_version = before;
        self.after_version = after;
        self
    }

    pub fn detail(mut self, detail: serde_json::Value) -> Self {
        self.detail = detail;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_action_reads_back_from_its_spelling() {
        for action in AuditAction::ALL {
            assert_eq!(AuditAction::parse(action.as_str()), Some(action));
            let json = serde_json::to_value(action).unwrap();
            assert_eq!(json, action.as_str());
            assert_eq!(serde_json::from_value::<AuditAction>(json).unwrap(), action);
        }
        assert_eq!(AuditAction::parse("cp.frobnicate"), None);
    }
}
