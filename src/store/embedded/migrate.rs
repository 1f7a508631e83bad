//! Applies `migrations/embedded/*.sql` in order, once each, checksummed.

use rusqlite::{Connection, OptionalExtension, params};
use sha2::{Digest, Sha256};

use crate::store::{StoreError, StoreResult};

/// The steps compiled into this binary, in order. Never edit one once released.
const STEPS: &[(u32, &str, &str)] = &[
    (
        1,
        "0001_init",
        include_str!("../../../migrations/embedded/0001_init.sql"),
    ),
    (
        2,
        "0002_episodes",
        include_str!("../../../migrations/embedded/0002_episodes.sql"),
    ),
    (
        3,
        "0003_training_runs",
        include_str!("../../../migrations/embedded/0003_training_runs.sql"),
    ),
    (
        4,
        "0004_episode_owner",
        include_str!("../../../migrations/embedded/0004_episode_owner.sql"),
    ),
    (
        5,
        "0005_pending_cps",
        include_str!("../../../migrations/embedded/0005_pending_cps.sql"),
    ),
    (
        6,
        "0006_leases",
        include_str!("../../../migrations/embedded/0006_leases.sql"),
    ),
];

/// Applies the pending steps; returns how many ran.
pub fn apply(conn: &mut Connection) -> StoreResult<usize> {
    conn.execute_batch(
        "CREATE TABLE IF NOT EXISTS schema_migrations (
            version    INTEGER PRIMARY KEY,
            name       TEXT NOT NULL,
            checksum   TEXT NOT NULL,
            applied_at TEXT NOT NULL
        )",
    )?;
    let mut applied = 0;
    for (version, name, sql) in STEPS {
        let checksum = hex::encode(Sha256::digest(sql.as_bytes()));
        let recorded: Option<String> = conn
            .query_row(
                "SELECT checksum FROM schema_migrations WHERE version = ?1",
                [version],
                |row| row.get(0),
            )
            .optional()?;
        match recorded {
            Some(existing) if existing == checksum => continue,
            Some(_) => {
                return Err(StoreError::internal(format!(
                    "migration {name} was changed after it was applied (checksum differs); \
                     add a new migration instead of editing an applied one"
                )));
            }
            None => {}
        }
        let tx = conn.transaction()?;
        tx.execute_batch(sql)
            .map_err(|e| StoreError::caused(format!("migration {name} failed"), e))?;
        tx.execute(
            "INSERT INTO schema_migrations (version, name, checksum, applied_at) VALUES (?1, ?2, ?3, ?4)",
            params![version, name, checksum, chrono::Utc::now().to_rfc3339()],
        )
        ?;
        tx.commit()?;
        applied += 1;
    }
    Ok(applied)
}
