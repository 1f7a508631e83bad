//! [`BackupStore`] on SQLite. A snapshot is read in one read transaction (WAL: a consistent
//! view while the service keeps writing); a restore is one write transaction, so it lands
//! whole or not at all, the deletion of `replace` included.

use std::sync::Arc;

use async_trait::async_trait;
use rusqlite::{Connection, Transaction, params};
use uuid::Uuid;

use super::episodes::{EPISODE_COLUMNS, episode_from_row};
use super::{
    EmbeddedStore, KEY_COLUMNS, PATTERN_COLUMNS, audit_from_row, from_micros, insert_audit,
    internal, key_from_row, micros, pattern_from_row_at, search_text,
};
use crate::domain::{Activation, TrainingRun};
use crate::store::backup::{
    BackupStore, Contents, Progress, Snapshot, StoredEpisode, StoredKey, StoredPattern, StoredPlot,
    StoredReward, Tombstone,
};
use crate::store::{StoreError, StoreResult};

/// Data tables, children before the tables they reference.
const TABLES: &[&str] = &[
    "training_run_plots",
    "selection_activations",
    "training_runs",
    "patterns",
    "pattern_tombstones",
    "audit_log",
    "api_keys",
    "episodes",
    "preload_pins",
    "reward_stats",
];

fn json<T: serde::Serialize>(value: &T) -> StoreResult<String> {
    serde_json::to_string(value).map_err(|e| StoreError::Internal(e.to_string()))
}

fn decode<T: serde::de::DeserializeOwned>(doc: &str) -> StoreResult<T> {
    serde_json::from_str(doc)
        .map_err(|e| StoreError::Internal(format!("stored document unreadable: {e}")))
}

fn uuid(raw: &str) -> StoreResult<Uuid> {
    Uuid::parse_str(raw).map_err(|e| StoreError::Internal(format!("stored id {raw:?}: {e}")))
}

/// Every row of `sql`, each turned into a `T` by `row`.
fn all<T>(
    conn: &Connection,
    sql: &str,
    row: impl FnMut(&rusqlite::Row<'_>) -> rusqlite::Result<StoreResult<T>>,
) -> StoreResult<Vec<T>> {
    let mut stmt = conn.prepare(sql).map_err(internal)?;
    stmt.query_map([], row)
        .map_err(internal)?
        .map(|r| r.map_err(internal).and_then(|t| t))
        .collect()
}

fn count(conn: &Connection, sql: &str) -> StoreResult<u64> {
    conn.query_row(sql, [], |r| r.get::<_, i64>(0))
        .map(|n| n as u64)
        .map_err(internal)
}

fn contents(conn: &Connection) -> StoreResult<Contents> {
    let other = [
        "SELECT COUNT(*) FROM pattern_tombstones",
        "SELECT COUNT(*) FROM reward_stats",
        "SELECT COUNT(*) FROM preload_pins",
        "SELECT COUNT(*) FROM training_run_plots",
        "SELECT COUNT(*) FROM selection_activations",
        "SELECT COUNT(*) FROM change_counter WHERE seq > 0",
    ]
    .iter()
    .map(|sql| count(conn, sql))
    .sum::<StoreResult<u64>>()?;
    Ok(Contents {
        cps: count(conn, "SELECT COUNT(*) FROM patterns")?,
        audit: count(conn, "SELECT COUNT(*) FROM audit_log")?,
        keys: count(conn, "SELECT COUNT(*) FROM api_keys")?,
        episodes: count(conn, "SELECT COUNT(*) FROM episodes")?,
        runs: count(conn, "SELECT COUNT(*) FROM training_runs")?,
        other,
        unfinished_restore: false,
    })
}

fn read_snapshot(conn: &Connection, progress: &Progress) -> StoreResult<Snapshot> {
    let mut done = 0u64;
    let mut step = |n: usize| {
        done += n as u64;
        progress(done);
    };
    let mut s = Snapshot {
        change_counter: count(conn, "SELECT seq FROM change_counter WHERE only_row = 1")?,
        ..Snapshot::default()
    };
    s.patterns = all(
        conn,
        &format!("SELECT change_seq, {PATTERN_COLUMNS} FROM patterns"),
        |row| {
            let change_seq = row.get::<_, i64>(0)? as u64;
            Ok(pattern_from_row_at(row, 1)?.map(|cp| StoredPattern { change_seq, cp }))
        },
    )?;
    step(s.patterns.len());
    s.tombstones = all(
        conn,
        "SELECT id, change_seq FROM pattern_tombstones",
        |row| {
            let id: String = row.get(0)?;
            let change_seq = row.get::<_, i64>(1)? as u64;
            Ok(uuid(&id).map(|id| Tombstone { id, change_seq }))
        },
    )?;
    step(s.tombstones.len());
    s.audit = all(
        conn,
        "SELECT id, at_us, actor, role, action, target, before_version, after_version, detail
         FROM audit_log",
        audit_from_row,
    )?;
    step(s.audit.len());
    s.keys = all(
        conn,
        &format!("SELECT {KEY_COLUMNS}, secret_hash FROM api_keys"),
        |row| {
            let secret_hash: String = row.get(6)?;
            Ok(key_from_row(row)?.map(|key| StoredKey { key, secret_hash }))
        },
    )?;
    step(s.keys.len());
    s.episodes = all(
        conn,
        &format!("SELECT {EPISODE_COLUMNS}, import_key FROM episodes"),
        |row| {
            let import_key: Option<String> = row.get(16)?;
            Ok(episode_from_row(row)?.map(|episode| StoredEpisode {
                episode,
                import_key,
            }))
        },
    )?;
    step(s.episodes.len());
    s.rewards = all(
        conn,
        "SELECT state, cp_id, n, sum FROM reward_stats",
        |row| {
            let (state, cp): (String, String) = (row.get(0)?, row.get(1)?);
            let (n, sum): (i64, f64) = (row.get(2)?, row.get(3)?);
            Ok(uuid(&cp).map(|cp| StoredReward {
                state,
                cp,
                n: n as u64,
                sum,
            }))
        },
    )?;
    step(s.rewards.len());
    s.pins = all(
        conn,
        "SELECT cp_id FROM preload_pins ORDER BY position",
        |row| Ok(uuid(&row.get::<_, String>(0)?)),
    )?;
    step(usize::from(!s.pins.is_empty()));
    s.runs = all(conn, "SELECT doc FROM training_runs", |row| {
        Ok(decode::<TrainingRun>(&row.get::<_, String>(0)?))
    })?;
    step(s.runs.len());
    s.plots = all(
        conn,
        "SELECT run_id, name, svg FROM training_run_plots",
        |row| {
            let (run, name, svg): (String, String, String) =
                (row.get(0)?, row.get(1)?, row.get(2)?);
            Ok(uuid(&run).map(|run| StoredPlot { run, name, svg }))
        },
    )?;
    step(s.plots.len());
    s.activations = all(
        conn,
        "SELECT doc, deactivated_us FROM selection_activations",
        |row| {
            let (doc, deactivated): (String, Option<i64>) = (row.get(0)?, row.get(1)?);
            Ok(decode::<Activation>(&doc).map(|mut a| {
                a.deactivated_at = deactivated.map(from_micros);
                a
            }))
        },
    )?;
    step(s.activations.len());
    Ok(s)
}

fn write_snapshot(tx: &Transaction<'_>, s: &Snapshot, progress: &Progress) -> StoreResult<()> {
    let mut done = 0u64;
    let mut step = || {
        done += 1;
        progress(done);
    };
    tx.execute(
        "UPDATE change_counter SET seq = ?1 WHERE only_row = 1",
        [s.change_counter as i64],
    )
    .map_err(internal)?;
    for StoredPattern { change_seq, cp } in &s.patterns {
        let c = &cp.content;
        tx.execute(
            "INSERT INTO patterns (id, cp_num, name, participant, round, status, status_reason, version,
                                   created_us, updated_us, episode_id, change_seq, search_text, content)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)",
            params![
                cp.id.to_string(),
                c.cp_num,
                c.name.as_str(),
                c.participant.as_ref().map(|p| p.as_str()),
                c.round,
                cp.status.as_str(),
                cp.status_reason,
                cp.version as i64,
                micros(cp.created_at),
                micros(cp.updated_at),
                cp.episode_id.map(|e| e.to_string()),
                *change_seq as i64,
                search_text(c),
                json(c)?,
            ],
        )
        .map_err(internal)?;
        step();
    }
    for t in &s.tombstones {
        tx.execute(
            "INSERT INTO pattern_tombstones (id, change_seq) VALUES (?1, ?2)",
            params![t.id.to_string(), t.change_seq as i64],
        )
        .map_err(internal)?;
        step();
    }
    for entry in &s.audit {
        insert_audit(tx, entry)?;
        step();
    }
    for StoredKey { key, secret_hash } in &s.keys {
        tx.execute(
            "INSERT INTO api_keys (id, name, role, prefix, secret_hash, created_us, revoked_us)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
            params![
                key.id.to_string(),
                key.name,
                key.role.as_str(),
                key.prefix,
                secret_hash,
                micros(key.created_at),
                key.revoked_at.map(micros),
            ],
        )
        .map_err(internal)?;
        step();
    }
    for StoredEpisode {
        episode: e,
        import_key,
    } in &s.episodes
    {
        let o = e.outcome.unwrap_or_default();
        tx.execute(
            "INSERT INTO episodes (id, participant, round, condition, source, import_key, preload,
                                   preload_source, selection_id, created_us, has_outcome, outcome_us,
                                   time_elapsed, remaining_rocks, victim_harm, success, opened_by)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15, ?16, ?17)",
            params![
                e.id.to_string(),
                e.participant,
                e.round,
                e.condition,
                e.source,
                import_key,
                json(&e.preload)?,
                e.preload_source.as_str(),
                e.selection_id.map(|s| s.to_string()),
                micros(e.created_at),
                e.outcome.is_some(),
                e.outcome_at.map(micros),
                o.time_elapsed,
                o.remaining_rocks,
                o.victim_harm,
                o.success,
                e.opened_by.map(|k| k.to_string()),
            ],
        )
        .map_err(internal)?;
        step();
    }
    for r in &s.rewards {
        tx.execute(
            "INSERT INTO reward_stats (state, cp_id, n, sum) VALUES (?1, ?2, ?3, ?4)",
            params![r.state, r.cp.to_string(), r.n as i64, r.sum],
        )
        .map_err(internal)?;
        step();
    }
    for (position, cp) in s.pins.iter().enumerate() {
        tx.execute(
            "INSERT INTO preload_pins (position, cp_id) VALUES (?1, ?2)",
            params![position as i64, cp.to_string()],
        )
        .map_err(internal)?;
    }
    if !s.pins.is_empty() {
        step();
    }
    // Runs and activations go in oldest first: their `seq` gives the listings' order.
    for run in &s.runs {
        tx.execute(
            "INSERT INTO training_runs (id, status, created_us, doc) VALUES (?1, ?2, ?3, ?4)",
            params![
                run.id.to_string(),
                run.status.as_str(),
                micros(run.created_at),
                json(run)?
            ],
        )
        .map_err(internal)?;
        step();
    }
    for plot in &s.plots {
        tx.execute(
            "INSERT INTO training_run_plots (run_id, name, svg) VALUES (?1, ?2, ?3)",
            params![plot.run.to_string(), plot.name, plot.svg],
        )
        .map_err(internal)?;
        step();
    }
    for activation in &s.activations {
        // The document is kept as `activate` writes it; the column says when it ended.
        let doc = Activation {
            deactivated_at: None,
            ..activation.clone()
        };
        tx.execute(
            "INSERT INTO selection_activations (id, run_id, doc, activated_us, deactivated_us)
             VALUES (?1, ?2, ?3, ?4, ?5)",
            params![
                activation.id.to_string(),
                activation.run_id.to_string(),
                json(&doc)?,
                micros(activation.activated_at),
                activation.deactivated_at.map(micros),
            ],
        )
        .map_err(internal)?;
        step();
    }
    Ok(())
}

#[async_trait]
impl BackupStore for EmbeddedStore {
    async fn snapshot(&self, progress: Progress) -> StoreResult<Snapshot> {
        self.read(move |conn| {
            // One read transaction: every table as of the same commit.
            let tx = conn.unchecked_transaction().map_err(internal)?;
            let snapshot = read_snapshot(&tx, &progress)?;
            tx.finish().map_err(internal)?;
            Ok(snapshot)
        })
        .await
    }

    async fn contents(&self) -> StoreResult<Contents> {
        self.read(contents).await
    }

    async fn restore(
        &self,
        snapshot: Arc<Snapshot>,
        replace: bool,
        progress: Progress,
    ) -> StoreResult<()> {
        self.write(move |tx| {
            if replace {
                for table in TABLES {
                    tx.execute(&format!("DELETE FROM {table}"), [])
                        .map_err(internal)?;
                }
            } else {
                let held = contents(tx)?;
                if !held.is_empty() {
                    return Err(StoreError::Conflict(format!("the store holds {held}")));
                }
            }
            write_snapshot(tx, &snapshot, &progress)
        })
        .await
    }
}
