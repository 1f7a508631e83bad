//! [`PatternStore`] on SQLite: the `patterns` table (content as JSON beside the columns
//! listings filter on), its tombstones and the change counter.

use async_trait::async_trait;
use rusqlite::{Connection, OptionalExtension, Row, ToSql, Transaction, params};
use uuid::Uuid;

use super::EmbeddedStore;
use super::audit::insert_audit;
use crate::domain::{Actor, Pattern, PatternContent, Status, normalize};
use crate::store::shared::codec::{micros, search_text, to_json};
use crate::store::shared::rows::PatternRow;
use crate::store::shared::{audit, rules};
use crate::store::{
    Change, ChangeSet, Cursor, ImportReport, Page, PageRequest, PatternFilter, PatternStore,
    StoreError, StoreResult,
};

pub(super) const PATTERN_COLUMNS: &str =
    "id, status, status_reason, version, created_us, updated_us, episode_id, content";

/// Reads the [`PATTERN_COLUMNS`] that start at column `base`.
pub(super) fn pattern_row(row: &Row<'_>, base: usize) -> rusqlite::Result<PatternRow> {
    Ok(PatternRow {
        id: row.get(base)?,
        status: row.get(base + 1)?,
        status_reason: row.get(base + 2)?,
        version: row.get(base + 3)?,
        created_us: row.get(base + 4)?,
        updated_us: row.get(base + 5)?,
        episode_id: row.get(base + 6)?,
        content: row.get(base + 7)?,
        change_seq: None,
    })
}

pub(super) fn load_pattern(conn: &Connection, id: Uuid) -> StoreResult<Option<Pattern>> {
    conn.query_row(
        &format!("SELECT {PATTERN_COLUMNS} FROM patterns WHERE id = ?1"),
        [id.to_string()],
        |row| pattern_row(row, 0),
    )
    .optional()?
    .map(PatternRow::decode)
    .transpose()
}

pub(super) fn next_seq(tx: &Transaction<'_>) -> StoreResult<i64> {
    Ok(tx.query_row(
        "UPDATE change_counter SET seq = seq + 1 WHERE only_row = 1 RETURNING seq",
        [],
        |row| row.get(0),
    )?)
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
            .optional()?;
        if let Some(existing) = taken {
            return Err(rules::cp_num_taken(cp_num, &existing));
        }
    }
    let pattern = crate::store::new_pattern(content, episode_id, status);
    let seq = next_seq(tx)?;
    let c = &pattern.content;
    tx.execute(
        "INSERT INTO patterns (id, cp_num, name, participant, round, status, status_reason, version,
                               created_us, updated_us, episode_id, change_seq, search_text, content)
         VALUES (?1, ?2, ?3, ?4, ?5, ?11, NULL, ?12, ?6, ?6, ?7, ?8, ?9, ?10)",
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
            to_json(c)?,
            pattern.status.as_str(),
            pattern.version as i64,
        ],
    )?;
    insert_audit(tx, &audit::cp_created(actor, &pattern))?;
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
            let mut stmt = conn.prepare_cached(&sql)?;
            let params: Vec<&dyn ToSql> = values.iter().map(|v| v.as_ref() as &dyn ToSql).collect();
            let items = stmt
                .query_map(params.as_slice(), |row| pattern_row(row, 0))?
                .map(|r| r?.decode())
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
            let n: i64 = conn.query_row(
                &format!("SELECT COUNT(*) FROM patterns {clause}"),
                params.as_slice(),
                |r| r.get(0),
            )?;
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
            rules::check_update(
                pattern.version,
                pattern.content.cp_num,
                expected_version,
                content.cp_num,
            )?;
            let before = pattern.version;
            let audit = audit::cp_updated(&actor, id, before, Some(&pattern.content), &content);
            pattern.version = rules::next_version(before);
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
                    to_json(c)?,
                ],
            )?;
            insert_audit(tx, &audit)?;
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
            pattern.version = rules::next_version(before);
            pattern.updated_at = crate::store::now();
            pattern.status = status;
            pattern.status_reason = Some(reason.clone());
            let seq = next_seq(tx)?;
            tx.execute(
                "UPDATE patterns SET status = ?2, status_reason = ?3, version = ?4, updated_us = ?5, change_seq = ?6
                 WHERE id = ?1",
                params![id.to_string(), status.as_str(), reason, pattern.version as i64, micros(pattern.updated_at), seq],
            )?;
            insert_audit(tx, &audit::cp_status(&actor, id, status, &reason, Some(before)))?;
            Ok(pattern)
        })
        .await
    }

    async fn delete_pattern(&self, id: Uuid, actor: &Actor) -> StoreResult<()> {
        let actor = actor.clone();
        self.write(move |tx| {
            let pattern = load_pattern(tx, id)?.ok_or(StoreError::NotFound)?;
            let seq = next_seq(tx)?;
            tx.execute("DELETE FROM patterns WHERE id = ?1", [id.to_string()])?;
            tx.execute(
                "INSERT OR REPLACE INTO pattern_tombstones (id, change_seq) VALUES (?1, ?2)",
                params![id.to_string(), seq],
            )?;
            insert_audit(tx, &audit::cp_deleted(&actor, id, Some(&pattern)))
        })
        .await
    }

    async fn changes_between(&self, after: u64, upto: Option<u64>) -> StoreResult<ChangeSet> {
        self.read(move |conn| {
            let after = after as i64;
            let upto = upto.map_or(i64::MAX, |u| u.min(i64::MAX as u64) as i64);
            let latest: i64 = conn.query_row(
                "SELECT seq FROM change_counter WHERE only_row = 1",
                [],
                |r| r.get(0),
            )?;
            let mut changes = Vec::new();
            let mut stmt = conn.prepare_cached(&format!(
                "SELECT change_seq, {PATTERN_COLUMNS} FROM patterns WHERE change_seq > ?1 AND change_seq <= ?2"
            ))?;
            // The pattern columns follow the sequence number.
            let rows = stmt.query_map([after, upto], |row| {
                Ok((row.get::<_, i64>(0)?, pattern_row(row, 1)?))
            })?;
            for row in rows {
                let (seq, pattern) = row?;
                let pattern = pattern.decode()?;
                changes.push(Change {
                    seq: seq as u64,
                    id: pattern.id,
                    pattern: Some(pattern),
                });
            }
            let mut stmt = conn.prepare_cached(
                "SELECT change_seq, id FROM pattern_tombstones \
                 WHERE change_seq > ?1 AND change_seq <= ?2",
            )?;
            let rows = stmt.query_map([after, upto], |row| {
                Ok((row.get::<_, i64>(0)?, row.get::<_, String>(1)?))
            })?;
            for row in rows {
                let (seq, id) = row?;
                changes.push(Change {
                    seq: seq as u64,
                    id: Uuid::parse_str(&id)?,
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
