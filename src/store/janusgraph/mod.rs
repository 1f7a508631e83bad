//! The JanusGraph store: Gremlin over WebSocket (`wire`, tokio), the paper's graph
//! as the stored form.
//!
//! A CP is a `cp` vertex (identity, status, version, outcome, and its content as JSON so a
//! read returns exactly what was written) with `robot -has_cp->` and `participant -has_cp->`
//! edges, a `situation` vertex (flattened items and the full condition lists) and one
//! `human_action`/`robot_action` vertex per action on `has_*_action_k` edges, and a `listed`
//! edge from the robot and the participant that the listing and the change feed walk by its
//! indexes (migration 0008). Every write is one sessionless script, so the server commits it
//! as one transaction: the CP, its graph, the change counter and the audit entry together or
//! not at all.
//!
//! Everything carries `ns` (settings `janusgraph.namespace`): one server can hold several
//! isolated data sets (test runs, tenants). Other stores on JanusGraph (episodes, runs) add
//! their scripts under `scripts/`, a migration step, and call [`Gremlin::call`].

mod backup;
mod episodes;
pub mod gremlin;
mod leases;
pub mod migrate;
mod runs;
mod scripts;
mod wire;

use async_trait::async_trait;
use serde::Deserialize;
use serde_json::{Value, json};
use uuid::Uuid;

pub use gremlin::Gremlin;

use super::shared::codec::{micros, search_text, to_json};
use super::shared::rows::{AuditRow, KeyRow, PatternRow};
use super::shared::{audit, rules};
use super::{
    AuditFilter, AuditStore, Change, ChangeSet, Cursor, ImportReport, KeyStore, Page, PageRequest,
    PatternFilter, PatternStore, Store, StoreError, StoreResult,
};
use crate::config::JanusGraphSettings;
use crate::domain::{
    Action, Actor, ApiKey, AuditAction, AuditEntry, Pattern, PatternContent, Status, normalize,
};

#[derive(Clone)]
pub struct JanusGraphStore {
    gremlin: Gremlin,
    ns: String,
}

/// A namespace is part of every index key: keep it short and plain.
fn check_namespace(ns: &str) -> StoreResult<()> {
    let ok = !ns.is_empty()
        && ns.len() <= 64
        && ns
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(StoreError::internal(format!(
            "janusgraph.namespace {ns:?}: use 1 to 64 letters, digits, '-' or '_'"
        )))
    }
}

impl JanusGraphStore {
    /// Connects, applies the pending schema migrations and has the server compile the
    /// store's scripts; fails when the server does not answer, a migration fails or a
    /// script does not compile.
    pub async fn open(settings: &JanusGraphSettings) -> StoreResult<Self> {
        check_namespace(&settings.namespace)?;
        let gremlin = Gremlin::connect(&settings.url, settings.pool_size).await?;
        migrate::apply(&gremlin).await?;
        gremlin.compile(scripts::WITH_PRELUDE).await?;
        let store = Self {
            gremlin,
            ns: settings.namespace.clone(),
        };
        store.list_older_cps().await?;
        Ok(store)
    }

    /// Gives the CPs this namespace held before migration 0008 their `listed` edges, in
    /// batches, and counts them by status if the counter does not hold the counts yet
    /// (0009); a no-op once the namespace's counter says both are done.
    async fn list_older_cps(&self) -> StoreResult<()> {
        #[derive(Deserialize)]
        struct Left {
            left: bool,
        }
        while self
            .write::<Left>(scripts::LISTING_BACKFILL, json!({ "limit": 500 }))
            .await?
            .left
        {}
        Ok(())
    }

    pub fn namespace(&self) -> &str {
        &self.ns
    }

    pub fn gremlin(&self) -> &Gremlin {
        &self.gremlin
    }

    /// Runs a reading script (of this or another store on JanusGraph) with `ns` added to
    /// `params`.
    pub async fn call<T: serde::de::DeserializeOwned>(
        &self,
        script: &str,
        params: Value,
    ) -> StoreResult<T> {
        self.gremlin.call(script, &self.with_ns(params)).await
    }

    /// [`JanusGraphStore::call`] for a script that writes.
    pub async fn write<T: serde::de::DeserializeOwned>(
        &self,
        script: &str,
        params: Value,
    ) -> StoreResult<T> {
        self.gremlin.call_write(script, &self.with_ns(params)).await
    }

    /// [`Self::write`] past this process's write queue (see [`Gremlin::call_write_unqueued`]).
    pub async fn write_unqueued<T: serde::de::DeserializeOwned>(
        &self,
        script: &str,
        params: Value,
    ) -> StoreResult<T> {
        self.gremlin
            .call_write_unqueued(script, &self.with_ns(params))
            .await
    }

    fn with_ns(&self, mut params: Value) -> Value {
        if let Value::Object(map) = &mut params {
            map.insert("ns".into(), Value::String(self.ns.clone()));
        }
        params
    }
}

/// The `cp` vertex's properties that follow from the content (a null clears one).
fn content_props(c: &PatternContent) -> StoreResult<serde_json::Map<String, Value>> {
    let outcome = c.outcome.as_ref();
    let props = json!({
        "name": c.name.as_str(),
        "participant": c.participant.as_ref().map(|p| p.as_str()),
        "round": c.round,
        "event_time_us": c.event_time.map(micros),
        "search_text": search_text(c),
        "content": to_json(c)?,
        "time_elapsed": outcome.map(|o| o.time_elapsed),
        "ticks_lasted": outcome.map(|o| o.ticks_lasted),
        "remaining_rocks": outcome.map(|o| o.remaining_rocks),
        "victim_harm": outcome.map(|o| o.victim_harm),
        "success": outcome.map(|o| o.success),
    });
    match props {
        Value::Object(map) => Ok(map),
        _ => unreachable!("json! of an object literal is an object"),
    }
}

/// All of a `cp` vertex's properties but its change sequence: who it is, where it stands,
/// and what follows from the content.
pub(crate) fn cp_props(cp: &Pattern) -> StoreResult<serde_json::Map<String, Value>> {
    let mut props = content_props(&cp.content)?;
    for (k, v) in [
        ("cp_id", json!(cp.id.to_string())),
        ("cp_num", json!(cp.content.cp_num)),
        ("status", json!(cp.status.as_str())),
        ("status_reason", json!(cp.status_reason)),
        ("version", json!(cp.version)),
        ("created_us", json!(micros(cp.created_at))),
        ("updated_us", json!(micros(cp.updated_at))),
        ("episode_id", json!(cp.episode_id.map(|e| e.to_string()))),
    ] {
        props.insert(k.into(), v);
    }
    Ok(props)
}

fn action_props(a: &Action) -> Value {
    json!({
        "action": a.action.as_ref().map(|t| t.as_str()),
        "object": a.object.as_ref().map(|t| t.as_str()),
        "location": a.location.as_ref().map(|t| t.as_str()),
        "actor": a.actor.as_ref().map(|t| t.as_str()),
    })
}

/// The situation and action vertices of a CP, as the create/update scripts write them.
fn graph_form(c: &PatternContent) -> StoreResult<Value> {
    let flat = &c.situation_flat;
    let steps: Vec<Value> = c
        .steps
        .iter()
        .enumerate()
        .map(|(k, step)| {
            json!({
                "k": k,
                "human": step.human.as_ref().map(action_props),
                "robot": step.robot.as_ref().map(action_props),
            })
        })
        .collect();
    Ok(json!({
        "participant": c.participant.as_ref().map(|p| p.as_str()),
        "situation": {
            "object": flat.object.as_ref().map(|t| t.as_str()),
            "location": flat.location.as_ref().map(|t| t.as_str()),
            "actor": flat.actor.as_ref().map(|t| t.as_str()),
            "conditions": to_json(&c.situation)?,
            "end_conditions": to_json(&c.end_conditions)?,
        },
        "steps": steps,
    }))
}

/// An audit entry as the scripts' `audit` closure stores it.
pub(crate) fn audit_props(entry: &AuditEntry) -> Value {
    serde_json::to_value(AuditRow::encode(entry)).unwrap_or_default()
}

/// The answer of a script that may refuse: `{"error": ...}` or the value.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Outcome<T> {
    Refused {
        error: String,
        /// What the script found when a rule's comparison failed.
        #[serde(default)]
        current: Option<u64>,
        #[serde(default)]
        cp_num: Option<u32>,
    },
    Done(T),
}

#[derive(Debug, Deserialize)]
struct CreateResult {
    #[serde(default)]
    conflict: Option<String>,
}

fn refused(error: &str, id: Uuid) -> StoreError {
    match error {
        "not_found" => StoreError::NotFound,
        "conflict" => rules::key_taken(),
        "last_admin" => rules::last_admin(),
        other => StoreError::internal(format!("JanusGraph refused a write to {id}: {other}")),
    }
}

impl JanusGraphStore {
    /// One `d.cps` entry of the create script, and the pattern it stores.
    fn new_cp(
        &self,
        content: PatternContent,
        episode_id: Option<Uuid>,
        status: Status,
        actor: &Actor,
    ) -> StoreResult<(Value, Pattern)> {
        let pattern = super::new_pattern(content, episode_id, status);
        let c = &pattern.content;
        let props = cp_props(&pattern)?;
        let audit = audit::cp_created(actor, &pattern);
        let entry =
            json!({ "props": props, "graph": graph_form(c)?, "audit": audit_props(&audit) });
        Ok((entry, pattern))
    }
}

#[async_trait]
impl PatternStore for JanusGraphStore {
    async fn create_pattern_as(
        &self,
        content: PatternContent,
        episode_id: Option<Uuid>,
        status: Status,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        let cp_num = content.cp_num;
        let (entry, pattern) = self.new_cp(content, episode_id, status, actor)?;
        let results: Vec<CreateResult> = self
            .write(scripts::CP_CREATE, json!({ "cps": [entry] }))
            .await?;
        match results.first() {
            // The id is new to this request: a CP holding the cp_num under it is this one,
            // stored by a run whose commit failed on the way back, then re-run.
            Some(CreateResult {
                conflict: Some(existing),
            }) if *existing == pattern.id.to_string() => Ok(pattern),
            Some(CreateResult {
                conflict: Some(existing),
            }) => Err(rules::cp_num_taken(cp_num.unwrap_or_default(), existing)),
            Some(_) => Ok(pattern),
            None => Err(StoreError::internal(
                "JanusGraph answered nothing for a create",
            )),
        }
    }

    async fn import_patterns(
        &self,
        contents: Vec<PatternContent>,
        actor: &Actor,
    ) -> StoreResult<ImportReport> {
        if contents.is_empty() {
            return Ok(ImportReport::default());
        }
        let entries = contents
            .into_iter()
            .map(|c| {
                self.new_cp(c, None, Status::Active, actor)
                    .map(|(entry, _)| entry)
            })
            .collect::<StoreResult<Vec<_>>>()?;
        // One script, so one transaction, per batch: each CP is all-or-nothing, and a
        // failed import re-run adds only what is missing (cp_num is unique). Batches keep
        // each transaction short: the study in one took over 15 s on a 3-node Cassandra at
        // QUORUM, and this replica's other writes wait behind it.
        let mut report = ImportReport::default();
        for batch in entries.chunks(IMPORT_BATCH) {
            let results: Vec<CreateResult> = self
                .write(scripts::CP_CREATE, json!({ "cps": batch }))
                .await?;
            let already_present = results.iter().filter(|r| r.conflict.is_some()).count();
            report.created += results.len() - already_present;
            report.already_present += already_present;
        }
        Ok(report)
    }

    async fn get_pattern(&self, id: Uuid) -> StoreResult<Option<Pattern>> {
        let row: Option<PatternRow> = self
            .call(scripts::CP_GET, json!({ "id": id.to_string() }))
            .await?;
        row.map(PatternRow::decode).transpose()
    }

    async fn list_patterns(
        &self,
        filter: &PatternFilter,
        page: PageRequest,
    ) -> StoreResult<Page<Pattern>> {
        let mut params = filter_params(filter);
        params["limit"] = json!(page.limit + 1);
        if let Some(cursor) = &page.after {
            params["after_key"] = json!(cursor.key);
            params["after_id"] = json!(cursor.id);
        }
        let rows: Vec<PatternRow> = self.call(scripts::CP_LIST, params).await?;
        let items = rows
            .into_iter()
            .map(PatternRow::decode)
            .collect::<StoreResult<Vec<_>>>()?;
        Ok(Page::from_overfetch(items, page.limit, |p| Cursor {
            key: micros(p.created_at),
            id: p.id.to_string(),
        }))
    }

    async fn count_patterns(&self, filter: &PatternFilter) -> StoreResult<u64> {
        let mut params = filter_params(filter);
        params["count"] = json!(true);
        self.call(scripts::CP_LIST, params).await
    }

    async fn update_pattern(
        &self,
        id: Uuid,
        expected_version: u64,
        content: PatternContent,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        let mut props = content_props(&content)?;
        props.insert("updated_us".into(), json!(micros(super::now())));
        props.insert(
            "version".into(),
            json!(rules::next_version(expected_version)),
        );
        // The script checks the version; when it writes, this read was of that version,
        // so the changes recorded are the edit's own.
        let stored = self.get_pattern(id).await?;
        let before = stored
            .as_ref()
            .filter(|cp| cp.version == expected_version)
            .map(|cp| &cp.content);
        let audit = audit::cp_updated(actor, id, expected_version, before, &content);
        let params = json!({
            "id": id.to_string(),
            "expected": expected_version,
            "cp_num": content.cp_num,
            "props": props,
            "graph": graph_form(&content)?,
            "audit": audit_props(&audit),
        });
        match self
            .write::<Outcome<PatternRow>>(scripts::CP_UPDATE, params)
            .await?
        {
            Outcome::Done(row) => row.decode(),
            // The script found another version or cp_num than ours: the rule says which error.
            Outcome::Refused {
                error,
                current: Some(current),
                cp_num,
            } if error == "moved" => {
                Err(
                    rules::check_update(current, cp_num, expected_version, content.cp_num)
                        .err()
                        .unwrap_or_else(|| {
                            StoreError::internal(format!(
                                "JanusGraph refused an update of {id} that keeps the rules"
                            ))
                        }),
                )
            }
            Outcome::Refused { error, .. } => Err(refused(&error, id)),
        }
    }

    async fn set_status(
        &self,
        id: Uuid,
        status: Status,
        reason: &str,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        // The script fills in the versions: only its transaction knows the one it raises.
        let audit = audit::cp_status(actor, id, status, reason, None);
        let params = json!({
            "id": id.to_string(),
            "status": status.as_str(),
            "reason": reason,
            "updated_us": micros(super::now()),
            "audit": audit_props(&audit),
        });
        match self
            .write::<Outcome<PatternRow>>(scripts::CP_STATUS, params)
            .await?
        {
            Outcome::Done(row) => row.decode(),
            Outcome::Refused { error, .. } => Err(refused(&error, id)),
        }
    }

    async fn delete_pattern(&self, id: Uuid, actor: &Actor) -> StoreResult<()> {
        // The script fills in the version and detail of the CP it deletes.
        let audit = audit::cp_deleted(actor, id, None);
        let params = json!({ "id": id.to_string(), "audit": audit_props(&audit) });
        match self
            .write::<Outcome<Value>>(scripts::CP_DELETE, params)
            .await?
        {
            Outcome::Done(_) => Ok(()),
            Outcome::Refused { error, .. } => Err(refused(&error, id)),
        }
    }

    async fn changes_between(&self, after: u64, upto: Option<u64>) -> StoreResult<ChangeSet> {
        #[derive(Deserialize)]
        struct Dead {
            cp_id: String,
            change_seq: u64,
        }
        #[derive(Deserialize)]
        struct Feed {
            latest: u64,
            live: Vec<PatternRow>,
            dead: Vec<Dead>,
        }
        // In pages up to `upto`, or to the latest sequence number of the first call: a replica
        // starting on 100,000 CPs would otherwise ask for all of them in one answer, which
        // outlasts every time limit. A CP written meanwhile has a number past that one, and
        // the next poll brings it.
        let mut changes = Vec::new();
        let mut from = after;
        let mut upto = upto;
        let mut counter = None;
        let latest = loop {
            let feed: Feed = self
                .call(
                    scripts::CP_CHANGES,
                    // Tombstones are few: the first call brings all of the range's.
                    json!({
                        "after": from,
                        "upto": upto,
                        "limit": CHANGES_PAGE,
                        "tombstones": counter.is_none(),
                    }),
                )
                .await?;
            let full_page = feed.live.len() == CHANGES_PAGE;
            for row in feed.live {
                let seq = row.change_seq.unwrap_or_default();
                from = from.max(seq);
                let pattern = row.decode()?;
                changes.push(Change {
                    seq,
                    id: pattern.id,
                    pattern: Some(pattern),
                });
            }
            for dead in feed.dead {
                changes.push(Change {
                    seq: dead.change_seq,
                    id: Uuid::parse_str(&dead.cp_id)
                        .map_err(|e| StoreError::caused("tombstone id", e))?,
                    pattern: None,
                });
            }
            let latest = *counter.get_or_insert(feed.latest);
            if !full_page || from >= *upto.get_or_insert(latest) {
                break latest;
            }
        };
        changes.sort_by_key(|c| c.seq);
        Ok(ChangeSet { latest, changes })
    }
}

fn filter_params(filter: &PatternFilter) -> Value {
    json!({
        "status": filter.status.map(Status::as_str),
        "participant": filter.participant,
        "round": filter.round,
        "cp_num": filter.cp_num,
        "episode_id": filter.episode_id.map(|e| e.to_string()),
        "text": filter.text.as_deref().map(normalize),
    })
}

#[async_trait]
impl AuditStore for JanusGraphStore {
    async fn append_audit(&self, entry: AuditEntry) -> StoreResult<()> {
        // One new vertex: it need not wait behind this process's CP writes (gremlin.rs).
        let _: Value = self
            .write_unqueued(
                scripts::AUDIT_APPEND,
                json!({ "entry": audit_props(&entry) }),
            )
            .await?;
        Ok(())
    }

    async fn list_audit(
        &self,
        filter: &AuditFilter,
        page: PageRequest,
    ) -> StoreResult<Page<AuditEntry>> {
        let mut params = json!({
            "target": filter.target,
            "action": filter.action.map(AuditAction::as_str),
            "actor": filter.actor,
            "from_us": filter.from.map(micros),
            "to_us": filter.to.map(micros),
            "limit": page.limit + 1,
        });
        if let Some(cursor) = &page.after {
            params["after_key"] = json!(cursor.key);
            params["after_id"] = json!(cursor.id);
        }
        let rows: Vec<AuditRow> = self.call(scripts::AUDIT_LIST, params).await?;
        let items = rows
            .into_iter()
            .map(AuditRow::decode)
            .collect::<StoreResult<Vec<_>>>()?;
        Ok(Page::from_overfetch(items, page.limit, |e| Cursor {
            key: micros(e.at),
            id: e.id.to_string(),
        }))
    }
}

#[async_trait]
impl KeyStore for JanusGraphStore {
    async fn create_key(&self, key: &ApiKey, secret_hash: &str, actor: &Actor) -> StoreResult<()> {
        let audit = audit::key_created(actor, key);
        let params = json!({
            "key": {
                "key_id": key.id.to_string(),
                "name": key.name,
                "role": key.role.as_str(),
                "prefix": key.prefix,
                "secret_hash": secret_hash,
                "created_us": micros(key.created_at),
            },
            "audit": audit_props(&audit),
        });
        match self
            .write::<Outcome<Value>>(scripts::KEY_CREATE, params)
            .await
        {
            Ok(Outcome::Done(_)) => Ok(()),
            Ok(Outcome::Refused { error, .. }) => Err(refused(&error, key.id)),
            // Two registrations racing: the unique index caught the second.
            Err(StoreError::Conflict(_)) => Err(rules::key_taken()),
            Err(e) => Err(e),
        }
    }

    async fn find_key(&self, secret_hash: &str) -> StoreResult<Option<ApiKey>> {
        let rows: Vec<KeyRow> = self
            .call(scripts::KEY_READ, json!({ "hash": secret_hash }))
            .await?;
        rows.into_iter().next().map(KeyRow::decode).transpose()
    }

    async fn list_keys(&self) -> StoreResult<Vec<ApiKey>> {
        let rows: Vec<KeyRow> = self.call(scripts::KEY_READ, json!({})).await?;
        rows.into_iter().map(KeyRow::decode).collect()
    }

    async fn revoke_key(&self, id: Uuid, actor: &Actor) -> StoreResult<ApiKey> {
        // The script fills in the name of the key it revokes.
        let audit = audit::key_revoked(actor, id, None);
        let params = json!({
            "id": id.to_string(),
            "revoked_us": micros(super::now()),
            "audit": audit_props(&audit),
        });
        match self
            .write::<Outcome<KeyRow>>(scripts::KEY_REVOKE, params)
            .await?
        {
            Outcome::Done(row) => row.decode(),
            Outcome::Refused { error, .. } => Err(refused(&error, id)),
        }
    }
}

/// Live CPs per change-feed call (see `changes_since`).
const CHANGES_PAGE: usize = 1_000;

/// CPs per import transaction (see `import_patterns`). JanusGraph checks each unique
/// property a transaction sets against every vertex it has added, so a batch costs more
/// than linearly; one round trip per CP costs more still. On BerkeleyJE the study imported
/// at 56 CPs/s one at a time, ~140 in batches of 5 or 10 and ~90 in batches of 25
/// (`cargo bench --bench api`, once, with the batch size made a variable for the run).
const IMPORT_BATCH: usize = 10;

#[async_trait]
impl Store for JanusGraphStore {
    fn backend(&self) -> &'static str {
        "janusgraph"
    }

    // Any number of replicas may share one JanusGraph.
    fn shared(&self) -> bool {
        true
    }

    async fn ping(&self) -> StoreResult<()> {
        self.gremlin.expect_open(scripts::PING).await
    }
}

impl JanusGraphStore {
    /// The cheapest round trip to the server (`graph.isOpen()`, no storage read): the floor
    /// under every request, for the benches.
    pub async fn round_trip(&self) -> StoreResult<()> {
        self.gremlin.expect_open(scripts::ROUND_TRIP).await
    }
}
