//! Backing a store up and loading it back: everything a store holds as one [`Snapshot`],
//! read and written with every id, version, timestamp and change sequence number kept, so a
//! restored store answers exactly as the original did (the match index's change feed and a
//! training run's `change_seq` included). The file format lives in `crate::backup`.
//!
//! A field a store gains must be carried here and written by both backends' `restore`;
//! `tests/backup.rs` compares what the read methods answer before and after a round trip,
//! so give the new field a value in its `populate`.

use std::sync::Arc;

use async_trait::async_trait;
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use super::StoreResult;
use crate::domain::{Activation, ApiKey, AuditEntry, Episode, Pattern, TrainingRun};

/// A CP with the change-feed sequence number of its last write.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredPattern {
    pub change_seq: u64,
    pub cp: Pattern,
}

/// A deleted CP, so change-feed readers drop it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tombstone {
    pub id: Uuid,
    pub change_seq: u64,
}

/// An API key with the SHA-256 of its secret (the secret itself is never stored).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredKey {
    pub key: ApiKey,
    pub secret_hash: String,
}

/// An episode with the key that makes an earlier study's round import once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredEpisode {
    pub episode: Episode,
    pub import_key: Option<String>,
}

/// The reward statistics of one CP in one state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredReward {
    pub state: String,
    pub cp: Uuid,
    pub n: u64,
    pub sum: f64,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoredPlot {
    pub run: Uuid,
    pub name: String,
    pub svg: String,
}

/// Everything one store holds. [`Snapshot::sort`] puts every section in its canonical
/// order, which depends on the data only, never on the backend.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Snapshot {
    /// The last change sequence number handed out (at least every `change_seq` below).
    pub change_counter: u64,
    pub patterns: Vec<StoredPattern>,
    pub tombstones: Vec<Tombstone>,
    pub audit: Vec<AuditEntry>,
    pub keys: Vec<StoredKey>,
    pub episodes: Vec<StoredEpisode>,
    pub rewards: Vec<StoredReward>,
    /// The operator's pinned preload, in order.
    pub pins: Vec<Uuid>,
    pub runs: Vec<TrainingRun>,
    pub plots: Vec<StoredPlot>,
    /// The selection history with each entry's `deactivated_at`; at most one is open.
    pub activations: Vec<Activation>,
}

impl Snapshot {
    /// Records it holds (the pin list counts as one when not empty), for progress bars.
    pub fn records(&self) -> u64 {
        (self.patterns.len()
            + self.tombstones.len()
            + self.audit.len()
            + self.keys.len()
            + self.episodes.len()
            + self.rewards.len()
            + usize::from(!self.pins.is_empty())
            + self.runs.len()
            + self.plots.len()
            + self.activations.len()) as u64
    }

    /// Oldest first where things have a time (id as the tie-break), else by key.
    pub fn sort(&mut self) {
        self.patterns.sort_by_key(|p| (p.cp.created_at, p.cp.id));
        self.tombstones.sort_by_key(|t| (t.change_seq, t.id));
        self.audit.sort_by_key(|e| (e.at, e.id));
        self.keys.sort_by_key(|k| (k.key.created_at, k.key.id));
        self.episodes
            .sort_by_key(|e| (e.episode.created_at, e.episode.id));
        self.rewards
            .sort_by(|a, b| (&a.state, a.cp).cmp(&(&b.state, b.cp)));
        self.runs.sort_by_key(|r| (r.created_at, r.id));
        self.plots
            .sort_by(|a, b| (a.run, &a.name).cmp(&(b.run, &b.name)));
        self.activations.sort_by_key(|a| (a.activated_at, a.id));
    }
}

/// What a store holds, in counts, so a restore can refuse a store that is not empty.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Contents {
    pub cps: u64,
    pub audit: u64,
    pub keys: u64,
    pub episodes: u64,
    pub runs: u64,
    /// Tombstones, rewards, pins, plots, activations or a change counter above 0.
    pub other: u64,
    /// A restore began here and did not finish (JanusGraph writes a restore in batches).
    pub unfinished_restore: bool,
}

impl Contents {
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

impl std::fmt::Display for Contents {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.unfinished_restore {
            return f.write_str("the data of a restore that did not finish");
        }
        let parts: Vec<String> = [
            (self.cps, "CPs"),
            (self.audit, "audit entries"),
            (self.keys, "API keys"),
            (self.episodes, "episodes"),
            (self.runs, "training runs"),
            (self.other, "other records"),
        ]
        .into_iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, what)| format!("{n} {what}"))
        .collect();
        if parts.is_empty() {
            f.write_str("nothing")
        } else {
            f.write_str(&parts.join(", "))
        }
    }
}

/// Told how many records are done so far (monotonic), from any thread.
pub type Progress = Arc<dyn Fn(u64) + Send + Sync>;

#[async_trait]
pub trait BackupStore: Send + Sync {
    /// Everything the store holds, as of one moment: the embedded store reads it in one
    /// transaction; JanusGraph reads it in pages and starts over when a write landed in
    /// between (see its implementation). Sections come in any order; call [`Snapshot::sort`].
    async fn snapshot(&self, progress: Progress) -> StoreResult<Snapshot>;

    async fn contents(&self) -> StoreResult<Contents>;

    /// Loads `snapshot` as it is. Refused with `Conflict` when the store is not empty,
    /// unless `replace`, which first deletes everything the store holds.
    async fn restore(
        &self,
        snapshot: Arc<Snapshot>,
        replace: bool,
        progress: Progress,
    ) -> StoreResult<()>;
}
