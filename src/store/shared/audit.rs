//! The audit entry each write records, the same on both backends. Where only the writing
//! transaction knows a fact (a JanusGraph script reading the vertex it changes), the
//! backend passes `None` and its script fills that part in.

use serde_json::json;
use uuid::Uuid;

use super::rules;
use crate::domain::{
    Activation, Actor, ApiKey, AuditAction, AuditEntry, Episode, Outcome, Pattern, Status,
    TrainingRun,
};
use crate::store::episodes::RoundImportReport;
use crate::store::now;

fn entry(actor: &Actor, action: AuditAction, target: impl Into<String>) -> AuditEntry {
    AuditEntry::new(now(), actor, action, target)
}

pub(crate) fn cp_created(actor: &Actor, cp: &Pattern) -> AuditEntry {
    entry(actor, AuditAction::CpCreate, cp.id.to_string())
        .versions(None, Some(cp.version))
        .detail(json!({ "cp_num": cp.content.cp_num, "name": cp.content.name }))
}

/// A content change of the CP stored at version `before`.
pub(crate) fn cp_updated(actor: &Actor, id: Uuid, before: u64) -> AuditEntry {
    entry(actor, AuditAction::CpUpdate, id.to_string())
        .versions(Some(before), Some(rules::next_version(before)))
}

pub(crate) fn cp_status(
    actor: &Actor,
    id: Uuid,
    status: Status,
    reason: &str,
    before: Option<u64>,
) -> AuditEntry {
    entry(actor, AuditAction::for_status(status), id.to_string())
        .versions(before, before.map(rules::next_version))
        .detail(json!({ "reason": reason }))
}

pub(crate) fn cp_deleted(actor: &Actor, id: Uuid, stored: Option<&Pattern>) -> AuditEntry {
    let entry = entry(actor, AuditAction::CpDelete, id.to_string());
    match stored {
        Some(cp) => entry
            .versions(Some(cp.version), None)
            .detail(json!({ "cp_num": cp.content.cp_num, "name": cp.content.name })),
        None => entry,
    }
}

/// The round's outcome filled into a CP of the episode, stored at version `before`.
pub(crate) fn cp_outcome(actor: &Actor, cp: &Pattern, before: u64) -> AuditEntry {
    entry(actor, AuditAction::CpOutcome, cp.id.to_string())
        .versions(Some(before), Some(rules::next_version(before)))
        .detail(json!({ "episode_id": cp.episode_id }))
}

/// Robots' own writes are audited too: which memory a participant got matters.
pub(crate) fn episode_opened(actor: &Actor, episode: &Episode) -> AuditEntry {
    AuditEntry::new(
        episode.created_at,
        actor,
        AuditAction::EpisodeOpen,
        episode.id.to_string(),
    )
    .detail(json!({
        "participant": episode.participant, "round": episode.round,
        "condition": episode.condition, "preload": episode.preload,
    }))
}

pub(crate) fn episode_outcome(actor: &Actor, id: Uuid, outcome: &Outcome) -> AuditEntry {
    entry(actor, AuditAction::EpisodeOutcome, id.to_string())
        .detail(serde_json::to_value(outcome).unwrap_or_default())
}

/// The pins replaced: `(before, after)`.
pub(crate) fn preload_pinned(actor: &Actor, change: Option<(&[Uuid], &[Uuid])>) -> AuditEntry {
    let entry = entry(actor, AuditAction::PreloadPin, "preload");
    match change {
        Some((before, after)) => entry.detail(json!({ "before": before, "after": after })),
        None => entry,
    }
}

pub(crate) fn rounds_imported(actor: &Actor, report: Option<&RoundImportReport>) -> AuditEntry {
    let entry = entry(actor, AuditAction::StudyImportOutcomes, "episodes");
    match report {
        Some(report) => entry.detail(serde_json::to_value(report).unwrap_or_default()),
        None => entry,
    }
}

pub(crate) fn key_created(actor: &Actor, key: &ApiKey) -> AuditEntry {
    entry(actor, AuditAction::KeyCreate, key.id.to_string())
        .detail(json!({ "name": key.name, "role": key.role }))
}

pub(crate) fn key_revoked(actor: &Actor, id: Uuid, name: Option<&str>) -> AuditEntry {
    let entry = entry(actor, AuditAction::KeyRevoke, id.to_string());
    match name {
        Some(name) => entry.detail(json!({ "name": name })),
        None => entry,
    }
}

pub(crate) fn run_requested(actor: &Actor, run: &TrainingRun) -> AuditEntry {
    entry(actor, AuditAction::RunRequest, run.id.to_string())
        .detail(json!({ "trigger": run.trigger, "overrides": run.overrides }))
}

pub(crate) fn run_rejected(actor: &Actor, run: &TrainingRun) -> AuditEntry {
    let reason = run.review.as_ref().and_then(|r| r.reason.clone());
    entry(actor, AuditAction::RunReject, run.id.to_string()).detail(json!({ "reason": reason }))
}

/// `replaces` is the activation it closes (`Some(None)`: none was active).
pub(crate) fn selection_activated(
    actor: &Actor,
    activation: &Activation,
    replaces: Option<Option<&str>>,
) -> AuditEntry {
    let entry = entry(
        actor,
        AuditAction::SelectionActivate,
        activation.run_id.to_string(),
    );
    match replaces {
        Some(replaces) => entry.detail(json!({ "cps": activation.cps, "replaces": replaces })),
        None => entry,
    }
}
