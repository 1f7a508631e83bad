//! [`BackupStore`] on SQLite. A snapshot is read in one read transaction (WAL: a consistent
//! view while the service keeps writing); a restore is one write transaction, so it lands
//! whole or not at all, the deletion of `replace` included.

use std::sync::Arc;

use async_trait::async_trait;
use rusqlite::{Connection, Transaction, params};

use super::EmbeddedStore;
use super::audit::{AUDIT_COLUMNS, audit_row, insert_audit};
use super::episodes::{EPISODE_COLUMNS, episode_row};
use super::keys::{KEY_COLUMNS, key_row};
use super::patterns::{PATTERN_COLUMNS, pattern_row};
use super::runs::insert_run;
use crate::domain::{Activation, TrainingRun};
use crate::store::backup::{
    BackupStore, Contents, Progress, Snapshot, StoredEpisode, StoredKey, StoredPattern, StoredPlot,
    StoredReward, Tombstone,
};
use crate::store::shared::codec::{
    from_json as decode, from_micros, micros, search_text, stored_id as uuid, to_json as json,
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

/// Every row of `sql`, each read by `row` and turned into a `T` by `decode`.
fn all<R, T>(
    conn: &Connection,
    sql: &str,
    row: impl FnMut(&rusqlite::Row<'_>) -> rusqlite::Result<R>,
    decode: impl Fn(R) -> StoreResult<T>,
) -> StoreResult<Vec<T>> {
    let mut stmt = conn.prepare(sql)?;
    stmt.query_map([], row)?.map(|r| decode(r?)).collect()
}

fn count(conn: &Connection, sql: &str) -> StoreResult<u64> {
    conn.query_row(sql, [], |r| r.get::<_, i64>(0))
        .map(|n| n as u64)
        .map_err(StoreError::from)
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
        |row| Ok((row.get::<_, i64>(0)? as u64, pattern_row(row, 1)?)),
        |(change_seq, row)| {
            Ok(StoredPattern {
                change_seq,
                cp: row.decode()?,
            })
        },
    )?;
    step(s.patterns.len());
    s.tombstones = all(
        conn,
        "SELECT id, change_seq FROM pattern_tombstones",
        |row| Ok((row.get::<_, String>(0)?, row.get::<_, i64>(1)? as u64)),
        |(id, change_seq)| {
            Ok(Tombstone {
                id: uuid(&id)?,
                change_seq,
            })
        },
    )?;
    step(s.tombstones.len());
    s.audit = all(
        conn,
        &format!("SELECT {AUDIT_COLUMNS} FROM audit_log"),
        audit_row,
        |row| row.decode(),
    )?;
    step(s.audit.len());
    s.keys = all(
        conn,
        &format!("SELECT {KEY_COLUMNS}, secret_hash FROM api_keys"),
        |row| Ok((key_row(row)?, row.get::<_, String>(6)?)),
        |(row, secret_hash)| {
            Ok(StoredKey {
                key: row.decode()?,
                secret_hash,
            })
        },
    )?;
    step(s.keys.len());
    s.episodes = all(
        conn,
        &format!("SELECT {EPISODE_COLUMNS}, import_key FROM episodes"),
        |row| Ok((episode_row(row)?, row.get::<_, Option<String>>(16)?)),
        |(row, import_key)| {
            Ok(StoredEpisode {
                episode: row.decode()?,
                import_key,
            })
        },
    )?;
    step(s.episodes.len());
    s.rewards = all(
        conn,
        "SELECT state, cp_id, n, sum FROM reward_stats",
        |row| {
            Ok((
                row.get::<_, String>(0)?,
                row.get::<_, String>(1)?,
                row.get::<_, i64>(2)?,
                row.get::<_, f64>(3)?,
            ))
        },
        |(state, cp, n, sum)| {
            Ok(StoredReward {
                state,
                cp: uuid(&cp)?,
                n: n as u64,
                sum,
            })
        },
    )?;
    step(s.rewards.len());
    s.pins = all(
        conn,
        "SELECT cp_id FROM preload_pins ORDER BY position",
        |row| row.get::<_, String>(0),
        |cp| uuid(&cp),
    )?;
    step(usize::from(!s.pins.is_empty()));
    s.runs = all(
        conn,
        "SELECT doc FROM training_runs",
        |row| row.get::<_, String>(0),
        |doc| decode::<TrainingRun>(&doc),
    )?;
    step(s.runs.len());
    s.plots = all(
        conn,
        "SELECT run_id, name, svg FROM training_run_plots",
        |row| {
            Ok((
                row.get::<_, String>(0)?,
                row.get::<_, String>(1)?,
                row.get::<_, String>(2)?,
            ))
        },
        |(run, name, svg)| {
            Ok(StoredPlot {
                run: uuid(&run)?,
                name,
                svg,
            })
        },
    )?;
    step(s.plots.len());
    s.activations = all(
        conn,
        "SELECT doc, deactivated_us FROM selection_activations",
        |row| Ok((row.get::<_, String>(0)?, row.get::<_, Option<i64>>(1)?)),
        |(doc, deactivated)| {
            let mut a = decode::<Activation>(&doc)?;
            a.deactivated_at = deactivated.map(from_micros);
            Ok(a)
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
    )?;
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
        ?;
        step();
    }
    for t in &s.tombstones {
        tx.execute(
            "INSERT INTO pattern_tombstones (id, change_seq) VALUES (?1, ?2)",
            params![t.id.to_string(), t.change_seq as i64],
        )?;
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
        )?;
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
        ?;
        step();
    }
    for r in &s.rewards {
        tx.execute(
            "INSERT INTO reward_stats (state, cp_id, n, sum) VALUES (?1, ?2, ?3, ?4)",
            params![r.state, r.cp.to_string(), r.n as i64, r.sum],
        )?;
        step();
    }
    for (position, cp) in s.pins.iter().enumerate() {
        tx.execute(
            "INSERT INTO preload_pins (position, cp_id) VALUES (?1, ?2)",
            params![position as i64, cp.to_string()],
        )?;
    }
    if !s.pins.is_empty() {
        step();
    }
    // Runs and activations go in oldest first: their `seq` gives the listings' order.
    for run in &s.runs {
        insert_run(tx, run)?;
        step();
    }
    for plot in &s.plots {
        tx.execute(
            "INSERT INTO training_run_plots (run_id, name, svg) VALUES (?1, ?2, ?3)",
            params![plot.run.to_string(), plot.name, plot.svg],
        )?;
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
        )?;
        step();
    }
    Ok(())
}

#[async_trait]
impl BackupStore for EmbeddedStore {
    async fn snapshot(&self, progress: Progress) -> StoreResult<Snapshot> {
        self.read(move |conn| {
            // One read transaction: every table as of the same commit.
            let tx = conn.unchecked_transaction()?;
            let snapshot = read_snapshot(&tx, &progress)?;
            tx.finish()?;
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
                    tx.execute(&format!("DELETE FROM {table}"), [])?;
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
