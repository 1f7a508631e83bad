//! The default store: one SQLite file (WAL, synchronous commits) under the data
//! directory. CPs are kept as JSON documents beside the columns listings filter on;
//! the learning code reads them through the same trait as the graph store.

mod backup;
mod episodes;
mod migrate;
mod runs;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use async_trait::async_trait;
use chrono::{DateTime, Utc};
use rusqlite::{Connection, OpenFlags, OptionalExtension, Row, ToSql, Transaction, params};
use uuid::Uuid;

use super::{
    ApiKey, AuditEntry, AuditFilter, AuditStore, Change, ChangeSet, Cursor, ImportReport, KeyStore,
    Page, PageRequest, PatternFilter, PatternStore, Store, StoreError, StoreResult,
};
use crate::domain::{Actor, Pattern, PatternContent, Role, Status, normalize};

const FILE_NAME: &str = "cpmem.sqlite3";
const READERS: usize = 4;

#[derive(Clone)]
pub struct EmbeddedStore {
    inner: Arc<Inner>,
}

struct Inner {
    path: PathBuf,
    writer: Mutex<Connection>,
    readers: Vec<Mutex<Connection>>,
    next_reader: AtomicUsize,
}

impl EmbeddedStore {
    /// Opens (creating if needed) the store in `data_dir` and applies migrations.
    pub fn open(data_dir: &Path) -> StoreResult<Self> {
        std::fs::create_dir_all(data_dir).map_err(|e| {
            StoreError::Internal(format!(
                "cannot create data directory {}: {e}",
                data_dir.display()
            ))
        })?;
        let path = data_dir.join(FILE_NAME);
        let mut writer = Connection::open(&path)
            .map_err(|e| StoreError::Internal(format!("cannot open {}: {e}", path.display())))?;
        // WAL lets readers run beside the writer; FULL makes every acknowledged
        // commit survive a power cut, not only a process crash.
        writer
            .execute_batch(
                "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON;",
            )
            .map_err(internal)?;
        writer
            .busy_timeout(std::time::Duration::from_secs(5))
            .map_err(internal)?;
        migrate::apply(&mut writer)?;
        let readers = (0..READERS)
            .map(|_| {
                let conn = Connection::open_with_flags(
                    &path,
                    OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
                )
                .map_err(internal)?;
                conn.busy_timeout(std::time::Duration::from_secs(5))
                    .map_err(internal)?;
                Ok(Mutex::new(conn))
            })
            .collect::<StoreResult<Vec<_>>>()?;
        Ok(Self {
            inner: Arc::new(Inner {
                path,
                writer: Mutex::new(writer),
                readers,
                next_reader: AtomicUsize::new(0),
            }),
        })
    }

    pub fn path(&self) -> &Path {
        &self.inner.path
    }

    /// Runs a query on a reader connection, off the async workers.
    async fn read<T, F>(&self, f: F) -> StoreResult<T>
    where
        T: Send + 'static,
        F: FnOnce(&Connection) -> StoreResult<T> + Send + 'static,
    {
        let inner = self.inner.clone();
        run_blocking(move || {
            let start = inner.next_reader.fetch_add(1, Ordering::Relaxed);
            // Take the first idle reader, or wait for the round-robin one.
            let n = inner.readers.len();
            let guard = (0..n)
                .find_map(|i| inner.readers[(start + i) % n].try_lock().ok())
                .map_or_else(|| inner.readers[start % n].lock(), Ok)
                .map_err(|_| StoreError::Internal("reader connection poisoned".into()))?;
            f(&guard)
        })
        .await
    }

    /// Runs `f` in one immediate transaction: all of it is committed or none.
    async fn write<T, F>(&self, f: F) -> StoreResult<T>
    where
        T: Send + 'static,
        F: FnOnce(&Transaction<'_>) -> StoreResult<T> + Send + 'static,
    {
        let inner = self.inner.clone();
        run_blocking(move || {
            let mut conn = inner
                .writer
                .lock()
                .map_err(|_| StoreError::Internal("writer connection poisoned".into()))?;
            let tx = conn
                .transaction_with_behavior(rusqlite::TransactionBehavior::Immediate)
                .map_err(internal)?;
            let value = f(&tx)?;
            tx.commit().map_err(internal)?;
            Ok(value)
        })
        .await
    }
}

async fn run_blocking<T: Send + 'static>(
    f: impl FnOnce() -> StoreResult<T> + Send + 'static,
) -> StoreResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| StoreError::Internal(format!("store task failed: {e}")))?
}

fn internal(e: rusqlite::Error) -> StoreError {
    StoreError::Internal(e.to_string())
}

fn micros(t: DateTime<Utc>) -> i64 {
    t.timestamp_micros()
}

fn from_micros(us: i64) -> DateTime<Utc> {
    DateTime::from_timestamp_micros(us).unwrap_or_default()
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

const PATTERN_COLUMNS: &str =
    "id, status, status_reason, version, created_us, updated_us, episode_id, content";

fn pattern_from_row(row: &Row<'_>) -> rusqlite::Result<StoreResult<Pattern>> {
    pattern_from_row_at(row, 0)
}

/// Reads the [`PATTERN_COLUMNS`] that start at column `base`. The outer result is
/// SQLite's; the inner one says whether the stored values make a valid CP.
fn pattern_from_row_at(row: &Row<'_>, base: usize) -> rusqlite::Result<StoreResult<Pattern>> {
    let id: String = row.get(base)?;
    let status: String = row.get(base + 1)?;
    let status_reason: Option<String> = row.get(base + 2)?;
    let version: i64 = row.get(base + 3)?;
    let created: i64 = row.get(base + 4)?;
    let updated: i64 = row.get(base + 5)?;
    let episode: Option<String> = row.get(base + 6)?;
    let content: String = row.get(base + 7)?;
    let corrupt = |what: &str| StoreError::Internal(format!("stored CP {id}: bad {what}"));
    let assemble = || -> StoreResult<Pattern> {
        Ok(Pattern {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            status: Status::parse(&status).ok_or_else(|| corrupt("status"))?,
            status_reason: status_reason.clone(),
            version: u64::try_from(version).map_err(|_| corrupt("version"))?,
            created_at: from_micros(created),
            updated_at: from_micros(updated),
            episode_id: episode
                .as_deref()
                .map(Uuid::parse_str)
                .transpose()
                .map_err(|_| corrupt("episode id"))?,
            content: serde_json::from_str(&content).map_err(|_| corrupt("content"))?,
        })
    };
    Ok(assemble())
}

fn load_pattern(conn: &Connection, id: Uuid) -> StoreResult<Option<Pattern>> {
    conn.query_row(
        &format!("SELECT {PATTERN_COLUMNS} FROM patterns WHERE id = ?1"),
        [id.to_string()],
        pattern_from_row,
    )
    .optional()
    .map_err(internal)?
    .transpose()
}

fn next_seq(tx: &Transaction<'_>) -> StoreResult<i64> {
    tx.query_row(
        "UPDATE change_counter SET seq = seq + 1 WHERE only_row = 1 RETURNING seq",
        [],
        |row| row.get(0),
    )
    .map_err(internal)
}

fn insert_audit(tx: &Transaction<'_>, entry: &AuditEntry) -> StoreResult<()> {
    tx.execute(
        "INSERT INTO audit_log (id, at_us, actor, role, action, target, before_version, after_version, detail)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
        params![
            entry.id.to_string(),
            micros(entry.at),
            entry.actor,
            entry.role.as_str(),
            entry.action,
            entry.target,
            entry.before_version.map(|v| v as i64),
            entry.after_version.map(|v| v as i64),
            entry.detail.to_string(),
        ],
    )
    .map_err(internal)?;
    Ok(())
}

fn insert_pattern(
    tx: &Transaction<'_>,
    content: PatternContent,
    episode_id: Option<Uuid>,
    status: Status,
    actor: &Actor,
) -> StoreResult<Pattern> {
    if let Some(cp_num) = content.cp_num {
        let taken: Option<String> = tx
            .query_row("SELECT id FROM patterns WHERE cp_num = ?1", [cp_num], |r| {
                r.get(0)
            })
            .optional()
            .map_err(internal)?;
        if let Some(existing) = taken {
            return Err(StoreError::Conflict(format!(
                "cp_num {cp_num} is already stored as CP {existing}"
            )));
        }
    }
    let pattern = super::new_pattern(content, episode_id, status);
    let seq = next_seq(tx)?;
    let c = &pattern.content;
    tx.execute(
        "INSERT INTO patterns (id, cp_num, name, participant, round, status, status_reason, version,
                               created_us, updated_us, episode_id, change_seq, search_text, content)
         VALUES (?1, ?2, ?3, ?4, ?5, ?11, NULL, 1, ?6, ?6, ?7, ?8, ?9, ?10)",
        params![
            pattern.id.to_string(),
            c.cp_num,
            c.name.as_str(),
            c.participant.as_ref().map(|p| p.as_str()),
            c.round,
            micros(pattern.created_at),
            episode_id.map(|e| e.to_string()),
            seq,
            search_text(c),
            serde_json::to_string(c).map_err(|e| StoreError::Internal(e.to_string()))?,
            pattern.status.as_str(),
        ],
    )
    .map_err(internal)?;
    insert_audit(
        tx,
        &AuditEntry::new(actor, "cp.create", pattern.id.to_string())
            .versions(None, Some(1))
            .detail(serde_json::json!({ "cp_num": c.cp_num, "name": c.name })),
    )?;
    Ok(pattern)
}

/// Builds the WHERE clause of a CP listing; values go in as parameters.
fn pattern_where(
    filter: &PatternFilter,
    after: Option<&Cursor>,
) -> (String, Vec<Box<dyn ToSql + Send>>) {
    let mut clauses: Vec<&str> = Vec::new();
    let mut values: Vec<Box<dyn ToSql + Send>> = Vec::new();
    if let Some(status) = filter.status {
        clauses.push("status = ?");
        values.push(Box::new(status.as_str()));
    }
    if let Some(participant) = &filter.participant {
        clauses.push("participant = ?");
        values.push(Box::new(participant.clone()));
    }
    if let Some(round) = filter.round {
        clauses.push("round = ?");
        values.push(Box::new(round));
    }
    if let Some(cp_num) = filter.cp_num {
        clauses.push("cp_num = ?");
        values.push(Box::new(cp_num));
    }
    if let Some(episode) = filter.episode_id {
        clauses.push("episode_id = ?");
        values.push(Box::new(episode.to_string()));
    }
    if let Some(text) = &filter.text {
        clauses.push("instr(search_text, ?) > 0");
        values.push(Box::new(normalize(text)));
    }
    if let Some(cursor) = after {
        clauses.push("(created_us, id) > (?, ?)");
        values.push(Box::new(cursor.key));
        values.push(Box::new(cursor.id.clone()));
    }
    let sql = if clauses.is_empty() {
        String::new()
    } else {
        format!("WHERE {}", clauses.join(" AND "))
    };
    (sql, values)
}

#[async_trait]
impl PatternStore for EmbeddedStore {
    async fn create_pattern_as(
        &self,
        content: PatternContent,
        episode_id: Option<Uuid>,
        status: Status,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        let actor = actor.clone();
        self.write(move |tx| insert_pattern(tx, content, episode_id, status, &actor))
            .await
    }

    async fn import_patterns(
        &self,
        contents: Vec<PatternContent>,
        actor: &Actor,
    ) -> StoreResult<ImportReport> {
        let actor = actor.clone();
        // One transaction for the batch: each CP is then trivially all-or-nothing,
        // and one fsync instead of hundreds.
        self.write(move |tx| {
            let mut report = ImportReport::default();
            for content in contents {
                match insert_pattern(tx, content, None, Status::Active, &actor) {
                    Ok(_) => report.created += 1,
                    Err(StoreError::Conflict(_)) => report.already_present += 1,
                    Err(e) => return Err(e),
                }
            }
            Ok(report)
        })
        .await
    }

    async fn get_pattern(&self, id: Uuid) -> StoreResult<Option<Pattern>> {
        self.read(move |conn| load_pattern(conn, id)).await
    }

    async fn list_patterns(
        &self,
        filter: &PatternFilter,
        page: PageRequest,
    ) -> StoreResult<Page<Pattern>> {
        let filter = filter.clone();
        self.read(move |conn| {
            let (clause, mut values) = pattern_where(&filter, page.after.as_ref());
            values.push(Box::new(page.limit as i64 + 1));
            let sql = format!(
                "SELECT {PATTERN_COLUMNS} FROM patterns {clause} ORDER BY created_us, id LIMIT ?"
            );
            let mut stmt = conn.prepare_cached(&sql).map_err(internal)?;
            let params: Vec<&dyn ToSql> = values.iter().map(|v| v.as_ref() as &dyn ToSql).collect();
            let items = stmt
                .query_map(params.as_slice(), pattern_from_row)
                .map_err(internal)?
                .map(|r| r.map_err(internal).and_then(|p| p))
                .collect::<StoreResult<Vec<_>>>()?;
            Ok(Page::from_overfetch(items, page.limit, |p| Cursor {
                key: micros(p.created_at),
                id: p.id.to_string(),
            }))
        })
        .await
    }

    async fn count_patterns(&self, filter: &PatternFilter) -> StoreResult<u64> {
        let filter = filter.clone();
        self.read(move |conn| {
            let (clause, values) = pattern_where(&filter, None);
            let params: Vec<&dyn ToSql> = values.iter().map(|v| v.as_ref() as &dyn ToSql).collect();
            let n: i64 = conn
                .query_row(
                    &format!("SELECT COUNT(*) FROM patterns {clause}"),
                    params.as_slice(),
                    |r| r.get(0),
                )
                .map_err(internal)?;
            Ok(n as u64)
        })
        .await
    }

    async fn update_pattern(
        &self,
        id: Uuid,
        expected_version: u64,
        content: PatternContent,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        let actor = actor.clone();
        self.write(move |tx| {
            let mut pattern = load_pattern(tx, id)?.ok_or(StoreError::NotFound)?;
            if pattern.version != expected_version {
                return Err(StoreError::VersionConflict {
                    expected: expected_version,
                    current: pattern.version,
                });
            }
            if content.cp_num != pattern.content.cp_num {
                return Err(StoreError::Conflict("cp_num cannot be changed".into()));
            }
            let before = pattern.version;
            let changes = crate::store::edit_detail(&pattern.content, &content);
            pattern.version += 1;
            pattern.updated_at = crate::store::now();
            pattern.content = content;
            let seq = next_seq(tx)?;
            let c = &pattern.content;
            tx.execute(
                "UPDATE patterns SET name = ?2, participant = ?3, round = ?4, version = ?5, updated_us = ?6,
                        change_seq = ?7, search_text = ?8, content = ?9 WHERE id = ?1",
                params![
                    id.to_string(),
                    c.name.as_str(),
                    c.participant.as_ref().map(|p| p.as_str()),
                    c.round,
                    pattern.version as i64,
                    micros(pattern.updated_at),
                    seq,
                    search_text(c),
                    serde_json::to_string(c).map_err(|e| StoreError::Internal(e.to_string()))?,
                ],
            )
            .map_err(internal)?;
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "cp.update", id.to_string())
                    .versions(Some(before), Some(pattern.version))
                    .detail(changes),
            )?;
            Ok(pattern)
        })
        .await
    }

    async fn set_status(
        &self,
        id: Uuid,
        status: Status,
        reason: &str,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        let actor = actor.clone();
        let reason = reason.to_owned();
        self.write(move |tx| {
            let mut pattern = load_pattern(tx, id)?.ok_or(StoreError::NotFound)?;
            let before = pattern.version;
            pattern.version += 1;
            pattern.updated_at = crate::store::now();
            pattern.status = status;
            pattern.status_reason = Some(reason.clone());
            let seq = next_seq(tx)?;
            tx.execute(
                "UPDATE patterns SET status = ?2, status_reason = ?3, version = ?4, updated_us = ?5, change_seq = ?6
                 WHERE id = ?1",
                params![id.to_string(), status.as_str(), reason, pattern.version as i64, micros(pattern.updated_at), seq],
            )
            .map_err(internal)?;
            let action = match status {
                Status::Active => "cp.enable",
                Status::Disabled => "cp.disable",
                Status::Pending => "cp.pend",
            };
            insert_audit(
                tx,
                &AuditEntry::new(&actor, action, id.to_string())
                    .versions(Some(before), Some(pattern.version))
                    .detail(serde_json::json!({ "reason": reason })),
            )?;
            Ok(pattern)
        })
        .await
    }

    async fn delete_pattern(&self, id: Uuid, actor: &Actor) -> StoreResult<()> {
        let actor = actor.clone();
        self.write(move |tx| {
            let pattern = load_pattern(tx, id)?.ok_or(StoreError::NotFound)?;
            let seq = next_seq(tx)?;
            tx.execute("DELETE FROM patterns WHERE id = ?1", [id.to_string()]).map_err(internal)?;
            tx.execute(
                "INSERT OR REPLACE INTO pattern_tombstones (id, change_seq) VALUES (?1, ?2)",
                params![id.to_string(), seq],
            )
            .map_err(internal)?;
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "cp.delete", id.to_string())
                    .versions(Some(pattern.version), None)
                    .detail(serde_json::json!({ "cp_num": pattern.content.cp_num, "name": pattern.content.name })),
            )?;
            Ok(())
        })
        .await
    }

    async fn changes_since(&self, after: u64) -> StoreResult<ChangeSet> {
        self.read(move |conn| {
            let after = after as i64;
            let latest: i64 = conn
                .query_row(
                    "SELECT seq FROM change_counter WHERE only_row = 1",
                    [],
                    |r| r.get(0),
                )
                .map_err(internal)?;
            let mut changes = Vec::new();
            let mut stmt = conn
                .prepare_cached(&format!(
                    "SELECT change_seq, {PATTERN_COLUMNS} FROM patterns WHERE change_seq > ?1"
                ))
                .map_err(internal)?;
            let rows = stmt
                .query_map([after], |row| {
                    let seq: i64 = row.get(0)?;
                    // The pattern columns follow the sequence number.
                    let pattern = pattern_from_row_at(row, 1)?;
                    Ok((seq, pattern))
                })
                .map_err(internal)?;
            for row in rows {
                let (seq, pattern) = row.map_err(internal)?;
                let pattern = pattern?;
                changes.push(Change {
                    seq: seq as u64,
                    id: pattern.id,
                    pattern: Some(pattern),
                });
            }
            let mut stmt = conn
                .prepare_cached(
                    "SELECT change_seq, id FROM pattern_tombstones WHERE change_seq > ?1",
                )
                .map_err(internal)?;
            let rows = stmt
                .query_map([after], |row| {
                    Ok((row.get::<_, i64>(0)?, row.get::<_, String>(1)?))
                })
                .map_err(internal)?;
            for row in rows {
                let (seq, id) = row.map_err(internal)?;
                let id = Uuid::parse_str(&id).map_err(|e| StoreError::Internal(e.to_string()))?;
                changes.push(Change {
                    seq: seq as u64,
                    id,
                    pattern: None,
                });
            }
            changes.sort_by_key(|c| c.seq);
            Ok(ChangeSet {
                latest: latest as u64,
                changes,
            })
        })
        .await
    }
}

fn audit_from_row(row: &Row<'_>) -> rusqlite::Result<StoreResult<AuditEntry>> {
    let id: String = row.get(0)?;
    let at: i64 = row.get(1)?;
    let actor: String = row.get(2)?;
    let role: String = row.get(3)?;
    let action: String = row.get(4)?;
    let target: String = row.get(5)?;
    let before: Option<i64> = row.get(6)?;
    let after: Option<i64> = row.get(7)?;
    let detail: String = row.get(8)?;
    let corrupt = |what: &str| StoreError::Internal(format!("audit entry {id}: bad {what}"));
    Ok((|| {
        Ok(AuditEntry {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            at: from_micros(at),
            actor,
            role: Role::parse(&role).ok_or_else(|| corrupt("role"))?,
            action,
            target,
            before_version: before.map(|v| v as u64),
            after_version: after.map(|v| v as u64),
            detail: serde_json::from_str(&detail).map_err(|_| corrupt("detail"))?,
        })
    })())
}

#[async_trait]
impl AuditStore for EmbeddedStore {
    async fn append_audit(&self, entry: AuditEntry) -> StoreResult<()> {
        self.write(move |tx| insert_audit(tx, &entry)).await
    }

    async fn list_audit(
        &self,
        filter: &AuditFilter,
        page: PageRequest,
    ) -> StoreResult<Page<AuditEntry>> {
        let filter = filter.clone();
        self.read(move |conn| {
            let mut clauses: Vec<&str> = Vec::new();
            let mut values: Vec<Box<dyn ToSql>> = Vec::new();
            if let Some(target) = filter.target {
                clauses.push("target = ?");
                values.push(Box::new(target));
            }
            if let Some(action) = filter.action {
                clauses.push("action = ?");
                values.push(Box::new(action));
            }
            if let Some(actor) = filter.actor {
                clauses.push("actor = ?");
                values.push(Box::new(actor));
            }
            if let Some(from) = filter.from {
                clauses.push("at_us >= ?");
                values.push(Box::new(micros(from)));
            }
            if let Some(to) = filter.to {
                clauses.push("at_us < ?");
                values.push(Box::new(micros(to)));
            }
            if let Some(cursor) = &page.after {
                clauses.push("(at_us, id) < (?, ?)");
                values.push(Box::new(cursor.key));
                values.push(Box::new(cursor.id.clone()));
            }
            values.push(Box::new(page.limit as i64 + 1));
            let clause = if clauses.is_empty() { String::new() } else { format!("WHERE {}", clauses.join(" AND ")) };
            let sql = format!(
                "SELECT id, at_us, actor, role, action, target, before_version, after_version, detail
                 FROM audit_log {clause} ORDER BY at_us DESC, id DESC LIMIT ?"
            );
            let mut stmt = conn.prepare_cached(&sql).map_err(internal)?;
            let params: Vec<&dyn ToSql> = values.iter().map(|v| v.as_ref()).collect();
            let items = stmt
                .query_map(params.as_slice(), audit_from_row)
                .map_err(internal)?
                .map(|r| r.map_err(internal).and_then(|e| e))
                .collect::<StoreResult<Vec<_>>>()?;
            Ok(Page::from_overfetch(items, page.limit, |e| Cursor {
                key: micros(e.at),
                id: e.id.to_string(),
            }))
        })
        .await
    }
}

fn key_from_row(row: &Row<'_>) -> rusqlite::Result<StoreResult<ApiKey>> {
    let id: String = row.get(0)?;
    let name: String = row.get(1)?;
    let role: String = row.get(2)?;
    let prefix: String = row.get(3)?;
    let created: i64 = row.get(4)?;
    let revoked: Option<i64> = row.get(5)?;
    let corrupt = |what: &str| StoreError::Internal(format!("API key {id}: bad {what}"));
    Ok((|| {
        Ok(ApiKey {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            name,
            role: Role::parse(&role).ok_or_else(|| corrupt("role"))?,
            prefix,
            created_at: from_micros(created),
            revoked_at: revoked.map(from_micros),
        })
    })())
}

const KEY_COLUMNS: &str = "id, name, role, prefix, created_us, revoked_us";

/// Inside the revoking transaction, so two revocations cannot both pass the count.
fn refuse_revoking_the_last_admin(tx: &rusqlite::Transaction<'_>, id: Uuid) -> StoreResult<()> {
    let live_admins: i64 = tx
        .query_row(
            "SELECT COUNT(*) FROM api_keys WHERE role = 'admin' AND revoked_us IS NULL",
            [],
            |row| row.get(0),
        )
        .map_err(internal)?;
    let is_live_admin: bool = tx
        .query_row(
            "SELECT EXISTS(SELECT 1 FROM api_keys WHERE id = ?1 AND role = 'admin' AND revoked_us IS NULL)",
            [id.to_string()],
            |row| row.get(0),
        )
        .map_err(internal)?;
    if is_live_admin && live_admins <= 1 {
        return Err(StoreError::Conflict(super::LAST_ADMIN.into()));
    }
    Ok(())
}

#[async_trait]
impl KeyStore for EmbeddedStore {
    async fn create_key(&self, key: &ApiKey, secret_hash: &str, actor: &Actor) -> StoreResult<()> {
        let key = key.clone();
        let secret_hash = secret_hash.to_owned();
        let actor = actor.clone();
        self.write(move |tx| {
            tx.execute(
                "INSERT INTO api_keys (id, name, role, prefix, secret_hash, created_us) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![key.id.to_string(), key.name, key.role.as_str(), key.prefix, secret_hash, micros(key.created_at)],
            )
            .map_err(|e| match e {
                rusqlite::Error::SqliteFailure(f, _) if f.code == rusqlite::ErrorCode::ConstraintViolation => {
                    StoreError::Conflict("this key is already registered".into())
                }
                other => internal(other),
            })?;
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "key.create", key.id.to_string())
                    .detail(serde_json::json!({ "name": key.name, "role": key.role })),
            )
        })
        .await
    }

    async fn find_key(&self, secret_hash: &str) -> StoreResult<Option<ApiKey>> {
        let secret_hash = secret_hash.to_owned();
        self.read(move |conn| {
            conn.query_row(
                &format!("SELECT {KEY_COLUMNS} FROM api_keys WHERE secret_hash = ?1 AND revoked_us IS NULL"),
                [secret_hash],
                key_from_row,
            )
            .optional()
            .map_err(internal)?
            .transpose()
        })
        .await
    }

    async fn list_keys(&self) -> StoreResult<Vec<ApiKey>> {
        self.read(|conn| {
            let mut stmt = conn
                .prepare_cached(&format!(
                    "SELECT {KEY_COLUMNS} FROM api_keys ORDER BY created_us, id"
                ))
                .map_err(internal)?;
            stmt.query_map([], key_from_row)
                .map_err(internal)?
                .map(|r| r.map_err(internal).and_then(|k| k))
                .collect()
        })
        .await
    }

    async fn revoke_key(&self, id: Uuid, actor: &Actor) -> StoreResult<ApiKey> {
        let actor = actor.clone();
        self.write(move |tx| {
            refuse_revoking_the_last_admin(tx, id)?;
            let now = micros(crate::store::now());
            let changed = tx
                .execute(
                    "UPDATE api_keys SET revoked_us = ?2 WHERE id = ?1 AND revoked_us IS NULL",
                    params![id.to_string(), now],
                )
                .map_err(internal)?;
            if changed == 0 {
                return Err(StoreError::NotFound);
            }
            let key = tx
                .query_row(
                    &format!("SELECT {KEY_COLUMNS} FROM api_keys WHERE id = ?1"),
                    [id.to_string()],
                    key_from_row,
                )
                .map_err(internal)??;
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "key.revoke", id.to_string())
                    .detail(serde_json::json!({ "name": key.name })),
            )?;
            Ok(key)
        })
        .await
    }
}

#[async_trait]
impl Store for EmbeddedStore {
    fn backend(&self) -> &'static str {
        "embedded"
    }

    async fn ping(&self) -> StoreResult<()> {
        self.read(|conn| conn.query_row("SELECT 1", [], |_| Ok(())).map_err(internal))
            .await
    }
}
