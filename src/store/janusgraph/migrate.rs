//! Applies `migrations/janusgraph/*.groovy` in order, once each, checksummed; the graph
//! records each applied step as a `schema_migration` vertex.

use std::collections::HashSet;
use std::sync::{Mutex, OnceLock};

use serde::Deserialize;
use sha2::{Digest, Sha256};

use super::gremlin::{Gremlin, MIGRATION_TIMEOUT};
use super::scripts;
use crate::store::{StoreError, StoreResult};

/// The steps compiled into this binary, in order. Never edit one once released.
pub const STEPS: &[(u32, &str, &str)] = &[
    (
        1,
        "0001_schema",
        include_str!("../../../migrations/janusgraph/0001_schema.groovy"),
    ),
    (
        2,
        "0002_episodes",
        include_str!("../../../migrations/janusgraph/0002_episodes.groovy"),
    ),
    (
        3,
        "0003_training_runs",
        include_str!("../../../migrations/janusgraph/0003_training_runs.groovy"),
    ),
    (
        4,
        "0004_episode_owner",
        include_str!("../../../migrations/janusgraph/0004_episode_owner.groovy"),
    ),
    (
        5,
        "0005_leases",
        include_str!("../../../migrations/janusgraph/0005_leases.groovy"),
    ),
    (
        6,
        "0006_unique_cp_num",
        include_str!("../../../migrations/janusgraph/0006_unique_cp_num.groovy"),
    ),
    (
        7,
        "0007_read_modify_write_locks",
        include_str!("../../../migrations/janusgraph/0007_read_modify_write_locks.groovy"),
    ),
    (
        8,
        "0008_listed_edges",
        include_str!("../../../migrations/janusgraph/0008_listed_edges.groovy"),
    ),
    (
        9,
        "0009_status_counts",
        include_str!("../../../migrations/janusgraph/0009_status_counts.groovy"),
    ),
];

#[derive(Debug, Deserialize)]
struct Recorded {
    version: u32,
    name: String,
    checksum: String,
}

/// Which steps are recorded, and which of ours are not yet applied.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Status {
    pub applied: Vec<String>,
    pub pending: Vec<String>,
}

fn checksum(script: &str) -> String {
    hex::encode(Sha256::digest(script.as_bytes()))
}

async fn recorded(gremlin: &Gremlin) -> StoreResult<Vec<Recorded>> {
    let text = gremlin
        .run_plain(scripts::MIGRATIONS_APPLIED, MIGRATION_TIMEOUT)
        .await?;
    serde_json::from_str(&text).map_err(|e| StoreError::caused("reading the migration records", e))
}

pub async fn status(gremlin: &Gremlin) -> StoreResult<Status> {
    let mut done = recorded(gremlin).await?;
    done.sort_by_key(|r| r.version);
    let mut status = Status {
        applied: done.iter().map(|r| r.name.clone()).collect(),
        pending: Vec::new(),
    };
    for (version, name, _) in STEPS {
        if !done.iter().any(|r| r.version == *version) {
            status.pending.push((*name).to_owned());
        }
    }
    Ok(status)
}

/// Applies the pending steps; returns how many this call ran.
///
/// Steps guard themselves (a step whose first element exists answers `present`), so a
/// process that died between a step and its record, or two processes starting at once,
/// end in the same schema.
pub async fn apply(gremlin: &Gremlin) -> StoreResult<usize> {
    // Within one process (tests open many stores) apply once per server, one at a time.
    static DONE: OnceLock<Mutex<HashSet<String>>> = OnceLock::new();
    static RUNNING: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());
    let done = DONE.get_or_init(Default::default);
    let _one_at_a_time = RUNNING.lock().await;
    if done.lock().is_ok_and(|d| d.contains(gremlin.url())) {
        return Ok(0);
    }
    let ran = apply_steps(gremlin, STEPS).await?;
    if let Ok(mut d) = done.lock() {
        d.insert(gremlin.url().to_owned());
    }
    Ok(ran)
}

/// [`apply`] for a given list of steps, without the per-process memo (tests use it to
/// check how a broken or edited step is refused).
pub async fn apply_steps(gremlin: &Gremlin, steps: &[(u32, &str, &str)]) -> StoreResult<usize> {
    let recorded = recorded(gremlin).await?;
    let mut ran = 0;
    for (version, name, script) in steps {
        let sum = checksum(script);
        if let Some(r) = recorded.iter().find(|r| r.version == *version) {
            if r.checksum != sum {
                return Err(StoreError::internal(format!(
                    "JanusGraph migration {name} was changed after it was applied (checksum \
                     differs from the one recorded as {}); add a new migration instead of \
                     editing an applied one",
                    r.name
                )));
            }
            continue;
        }
        let answer = gremlin
            .run_plain(script, MIGRATION_TIMEOUT)
            .await
            .map_err(|e| match e {
                StoreError::Unavailable(m) => StoreError::Unavailable(m),
                other => StoreError::caused(format!("JanusGraph migration {name} failed"), other),
            })?;
        tracing::info!(migration = name, answer = %answer, "JanusGraph migration step done");
        let _: serde_json::Value = gremlin
            .call_write(
                scripts::MIGRATION_RECORD,
                &serde_json::json!({
                    "version": version,
                    "name": name,
                    "checksum": sum,
                    "applied_at": chrono::Utc::now().to_rfc3339(),
                }),
            )
            .await?;
        ran += 1;
    }
    Ok(ran)
}
