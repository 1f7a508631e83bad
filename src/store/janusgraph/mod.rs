//! The JanusGraph store: Gremlin over WebSocket (gremlin-client, tokio), the paper's graph
//! as the stored form.
//!
//! A CP is a `cp` vertex (identity, status, version, outcome, and its content as JSON so a
//! read returns exactly what was written) with `robot -has_cp->` and `participant -has_cp->`
//! edges, a `situation` vertex (flattened items and the full condition lists) and one
//! `human_action`/`robot_action` vertex per action on `has_*_action_k` edges. Every write is
//! one sessionless script, so the server commits it as one transaction: the CP, its graph,
//! the change counter and the audit entry together or not at all.
//!
//! Everything carries `ns` (settings `janusgraph.namespace`): one server can hold several
//! isolated data sets (test runs, tenants). Other stores on JanusGraph (episodes, runs) add
//! their scripts under `scripts/`, a migration step, and call [`Gremlin::call`].

mod backup;
mod episodes;
pub mod gremlin;
pub mod migrate;
mod runs;
mod scripts;

use async_trait::async_trait;
use chrono::{DateTime, Utc};
use serde::Deserialize;
use serde_json::{Value, json};
use uuid::Uuid;

pub use gremlin::Gremlin;

use super::{
    ApiKey, AuditEntry, AuditFilter, AuditStore, Change, ChangeSet, Cursor, ImportReport, KeyStore,
    Page, PageRequest, PatternFilter, PatternStore, Store, StoreError, StoreResult,
};
use crate::config::JanusGraphSettings;
use crate::domain::{Action, Actor, Pattern, PatternContent, Role, Status, normalize};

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
        Err(StoreError::Internal(format!(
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
        Ok(Self {
            gremlin,
            ns: settings.namespace.clone(),
        })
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

    fn with_ns(&self, mut params: Value) -> Value {
        if let Value::Object(map) = &mut params {
            map.insert("ns".into(), Value::String(self.ns.clone()));
        }
        params
    }
}

pub(crate) fn micros(t: DateTime<Utc>) -> i64 {
    t.timestamp_micros()
}

pub(crate) fn from_micros(us: i64) -> DateTime<Utc> {
    DateTime::from_timestamp_micros(us).unwrap_or_default()
}

fn to_json_text<T: serde::Serialize>(value: &T) -> StoreResult<String> {
    serde_json::to_string(value).map_err(|e| StoreError::Internal(e.to_string()))
}

/// The `cp` vertex's properties that follow from the content (a null clears one).
fn content_props(c: &PatternContent) -> StoreResult<serde_json::Map<String, Value>> {
    let outcome = c.outcome.as_ref();
    let props = json!({
        "name": c.name.as_str(),
        "participant": c.participant.as_ref().map(|p| p.as_str()),
        "round": c.round,
        "event_time_us": c.event_time.map(micros),
        "search_text": super::embedded::search_text(c),
        "content": to_json_text(c)?,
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
            "conditions": to_json_text(&c.situation)?,
            "end_conditions": to_json_text(&c.end_conditions)?,
        },
        "steps": steps,
    }))
}

pub(crate) fn audit_props(entry: &AuditEntry) -> Value {
    json!({
        "audit_id": entry.id.to_string(),
        "at_us": micros(entry.at),
        "actor": entry.actor,
        "role": entry.role.as_str(),
        "action": entry.action,
        "target": entry.target,
        "before_version": entry.before_version,
        "after_version": entry.after_version,
        "detail": entry.detail.to_string(),
    })
}

/// What the scripts answer for a `cp` vertex.
#[derive(Debug, Deserialize)]
pub(crate) struct CpRow {
    cp_id: String,
    status: String,
    status_reason: Option<String>,
    version: u64,
    created_us: i64,
    updated_us: i64,
    episode_id: Option<String>,
    content: String,
    change_seq: Option<u64>,
}

impl CpRow {
    pub(crate) fn into_pattern(self) -> StoreResult<Pattern> {
        let id = self.cp_id;
        let corrupt = |what: &str| StoreError::Internal(format!("stored CP {id}: bad {what}"));
        Ok(Pattern {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            status: Status::parse(&self.status).ok_or_else(|| corrupt("status"))?,
            status_reason: self.status_reason,
            version: self.version,
            created_at: from_micros(self.created_us),
            updated_at: from_micros(self.updated_us),
            episode_id: self
                .episode_id
                .as_deref()
                .map(Uuid::parse_str)
                .transpose()
                .map_err(|_| corrupt("episode id"))?,
            content: serde_json::from_str(&self.content).map_err(|_| corrupt("content"))?,
        })
    }
}

/// The answer of a script that may refuse: `{"error": ...}` or the value.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum Outcome<T> {
    Refused {
        error: String,
        #[serde(default)]
        current: Option<u64>,
    },
    Done(T),
}

#[derive(Debug, Deserialize)]
struct CreateResult {
    #[serde(default)]
    conflict: Option<String>,
}

#[derive(Debug, Deserialize)]
struct AuditRow {
    audit_id: String,
    at_us: i64,
    actor: String,
    role: String,
    action: String,
    target: String,
    before_version: Option<u64>,
    after_version: Option<u64>,
    detail: String,
}

impl AuditRow {
    fn into_entry(self) -> StoreResult<AuditEntry> {
        let id = self.audit_id;
        let corrupt = |what: &str| StoreError::Internal(format!("audit entry {id}: bad {what}"));
        Ok(AuditEntry {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            at: from_micros(self.at_us),
            actor: self.actor,
            role: Role::parse(&self.role).ok_or_else(|| corrupt("role"))?,
            action: self.action,
            target: self.target,
            before_version: self.before_version,
            after_version: self.after_version,
            detail: serde_json::from_str(&self.detail).map_err(|_| corrupt("detail"))?,
        })
    }
}

#[derive(Debug, Deserialize)]
struct KeyRow {
    key_id: String,
    name: String,
    role: String,
    prefix: String,
    created_us: i64,
    revoked_us: Option<i64>,
}

impl KeyRow {
    fn into_key(self) -> StoreResult<ApiKey> {
        let id = self.key_id;
        let corrupt = |what: &str| StoreError::Internal(format!("API key {id}: bad {what}"));
        Ok(ApiKey {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            name: self.name,
            role: Role::parse(&self.role).ok_or_else(|| corrupt("role"))?,
            prefix: self.prefix,
            created_at: from_micros(self.created_us),
            revoked_at: self.revoked_us.map(from_micros),
        })
    }
}

fn refused(error: &str, id: Uuid, expected: u64, current: Option<u64>) -> StoreError {
    match error {
        "not_found" => StoreError::NotFound,
        "version" => StoreError::VersionConflict {
            expected,
            current: current.unwrap_or_default(),
        },
        "cp_num" => StoreError::Conflict("cp_num cannot be changed".into()),
        "conflict" => StoreError::Conflict("this key is already registered".into()),
        "last_admin" => StoreError::Conflict(super::LAST_ADMIN.into()),
        other => StoreError::Internal(format!("JanusGraph refused a write to {id}: {other}")),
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
        let mut props = content_props(c)?;
        for (k, v) in [
            ("cp_id", json!(pattern.id.to_string())),
            ("cp_num", json!(c.cp_num)),
            ("status", json!(pattern.status.as_str())),
            ("version", json!(1)),
            ("created_us", json!(micros(pattern.created_at))),
            ("updated_us", json!(micros(pattern.updated_at))),
            ("episode_id", json!(episode_id.map(|e| e.to_string()))),
        ] {
            props.insert(k.into(), v);
        }
        let audit = AuditEntry::new(actor, "cp.create", pattern.id.to_string())
            .versions(None, Some(1))
            .detail(json!({ "cp_num": c.cp_num, "name": c.name }));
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
            Some(CreateResult {
                conflict: Some(existing),
            }) => Err(StoreError::Conflict(format!(
                "cp_num {} is already stored as CP {existing}",
                cp_num.unwrap_or_default()
            ))),
            Some(_) => Ok(pattern),
            None => Err(StoreError::Internal(
                "JanusGraph answered nothing for a create".into(),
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
        // One script for the batch: one transaction, one round trip (as the embedded
        // store does); each CP is then trivially all-or-nothing.
        let entries = contents
            .into_iter()
            .map(|c| {
                self.new_cp(c, None, Status::Active, actor)
                    .map(|(entry, _)| entry)
            })
            .collect::<StoreResult<Vec<_>>>()?;
        let results: Vec<CreateResult> = self
            .write(scripts::CP_CREATE, json!({ "cps": entries }))
            .await?;
        let already_present = results.iter().filter(|r| r.conflict.is_some()).count();
        Ok(ImportReport {
            created: results.len() - already_present,
            already_present,
        })
    }

    async fn get_pattern(&self, id: Uuid) -> StoreResult<Option<Pattern>> {
        let row: Option<CpRow> = self
            .call(scripts::CP_GET, json!({ "id": id.to_string() }))
            .await?;
        row.map(CpRow::into_pattern).transpose()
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
        let rows: Vec<CpRow> = self.call(scripts::CP_LIST, params).await?;
        let items = rows
            .into_iter()
            .map(CpRow::into_pattern)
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
        // The script checks the version; when it writes, this read was of that version,
        // so the changes recorded are the edit's own.
        let changes = match self.get_pattern(id).await? {
            Some(current) if current.version == expected_version => {
                super::edit_detail(&current.content, &content)
            }
            _ => Value::Null,
        };
        let audit = AuditEntry::new(actor, "cp.update", id.to_string()).detail(changes);
        let params = json!({
            "id": id.to_string(),
            "expected": expected_version,
            "cp_num": content.cp_num,
            "props": props,
            "graph": graph_form(&content)?,
            "audit": audit_props(&audit),
        });
        match self
            .write::<Outcome<CpRow>>(scripts::CP_UPDATE, params)
            .await?
        {
            Outcome::Done(row) => row.into_pattern(),
            Outcome::Refused { error, current } => {
                Err(refused(&error, id, expected_version, current))
            }
        }
    }

    async fn set_status(
        &self,
        id: Uuid,
        status: Status,
        reason: &str,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        let action = match status {
            Status::Active => "cp.enable",
            Status::Disabled => "cp.disable",
            Status::Pending => "cp.pend",
        };
        let audit =
            AuditEntry::new(actor, action, id.to_string()).detail(json!({ "reason": reason }));
        let params = json!({
            "id": id.to_string(),
            "status": status.as_str(),
            "reason": reason,
            "updated_us": micros(super::now()),
            "audit": audit_props(&audit),
        });
        match self
            .write::<Outcome<CpRow>>(scripts::CP_STATUS, params)
            .await?
        {
            Outcome::Done(row) => row.into_pattern(),
            Outcome::Refused { error, current } => Err(refused(&error, id, 0, current)),
        }
    }

    async fn delete_pattern(&self, id: Uuid, actor: &Actor) -> StoreResult<()> {
        let audit = AuditEntry::new(actor, "cp.delete", id.to_string());
        let params = json!({ "id": id.to_string(), "audit": audit_props(&audit) });
        match self
            .write::<Outcome<Value>>(scripts::CP_DELETE, params)
            .await?
        {
            Outcome::Done(_) => Ok(()),
            Outcome::Refused { error, current } => Err(refused(&error, id, 0, current)),
        }
    }

    async fn changes_since(&self, after: u64) -> StoreResult<ChangeSet> {
        #[derive(Deserialize)]
        struct Dead {
            cp_id: String,
            change_seq: u64,
        }
        #[derive(Deserialize)]
        struct Feed {
            latest: u64,
            live: Vec<CpRow>,
            dead: Vec<Dead>,
        }
        let feed: Feed = self
            .call(scripts::CP_CHANGES, json!({ "after": after }))
            .await?;
        let mut changes = Vec::with_capacity(feed.live.len() + feed.dead.len());
        for row in feed.live {
            let seq = row.change_seq.unwrap_or_default();
            let pattern = row.into_pattern()?;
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
                    .map_err(|e| StoreError::Internal(format!("tombstone id: {e}")))?,
                pattern: None,
            });
        }
        changes.sort_by_key(|c| c.seq);
        Ok(ChangeSet {
            latest: feed.latest,
            changes,
        })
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
        let _: Value = self
            .write(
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
            "action": filter.action,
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
            .map(AuditRow::into_entry)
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
        let audit = AuditEntry::new(actor, "key.create", key.id.to_string())
            .detail(json!({ "name": key.name, "role": key.role }));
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
            Ok(Outcome::Refused { error, current }) => Err(refused(&error, key.id, 0, current)),
            // Two registrations racing: the unique index caught the second.
            Err(StoreError::Conflict(_)) => Err(StoreError::Conflict(
                "this key is already registered".into(),
            )),
            Err(e) => Err(e),
        }
    }

    async fn find_key(&self, secret_hash: &str) -> StoreResult<Option<ApiKey>> {
        let rows: Vec<KeyRow> = self
            .call(scripts::KEY_READ, json!({ "hash": secret_hash }))
            .await?;
        rows.into_iter().next().map(KeyRow::into_key).transpose()
    }

    async fn list_keys(&self) -> StoreResult<Vec<ApiKey>> {
        let rows: Vec<KeyRow> = self.call(scripts::KEY_READ, json!({})).await?;
        rows.into_iter().map(KeyRow::into_key).collect()
    }

    async fn revoke_key(&self, id: Uuid, actor: &Actor) -> StoreResult<ApiKey> {
        let audit = AuditEntry::new(actor, "key.revoke", id.to_string());
        let params = json!({
            "id": id.to_string(),
            "revoked_us": micros(super::now()),
            "audit": audit_props(&audit),
        });
        match self
            .write::<Outcome<KeyRow>>(scripts::KEY_REVOKE, params)
            .await?
        {
            Outcome::Done(row) => row.into_key(),
            Outcome::Refused { error, current } => Err(refused(&error, id, 0, current)),
        }
    }
}

#[async_trait]
impl Store for JanusGraphStore {
    fn backend(&self) -> &'static str {
        "janusgraph"
    }

    async fn ping(&self) -> StoreResult<()> {
        let answer = self
            .gremlin
            .run_plain(scripts::PING, std::time::Duration::from_secs(2))
            .await?;
        if answer.contains("true") {
            Ok(())
        } else {
            Err(StoreError::Unavailable(format!(
                "the graph is not open ({answer})"
            )))
        }
    }
}
