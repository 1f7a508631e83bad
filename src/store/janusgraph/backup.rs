//! [`BackupStore`] on JanusGraph. Each script is its own transaction, so neither side is one
//! transaction here:
//! - a snapshot is read in pages; the change counter and the number of audit entries are
//!   read before and after, and the whole read starts over when they moved (every CP write
//!   raises the counter; keys, episodes, pins, outcomes and runs' reviews are audited).
//!   Reward statistics and a running training's progress are not covered by that check;
//! - a restore is written in batches between `restore_begin`, which marks the namespace's
//!   counter `restoring`, and `restore_finish`, which sets the counter and removes the mark.
//!   A restore that stops half-way leaves the mark: [`Contents::unfinished_restore`], and a
//!   later restore refuses the namespace until told to replace it.

use std::sync::Arc;

use async_trait::async_trait;
use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

use super::{JanusGraphStore, audit_props, content_props, graph_form, scripts};
use crate::domain::{Activation, RUN_PLOTS, TrainingRun};
use crate::store::backup::{
    BackupStore, Contents, Progress, Snapshot, StoredEpisode, StoredKey, StoredPattern, StoredPlot,
    StoredReward, Tombstone,
};
use crate::store::shared::codec::{from_micros, micros, stored_id as uuid, to_json as text};
use crate::store::shared::rows::{AuditRow, EpisodeRow, KeyRow, PatternRow};
use crate::store::{StoreError, StoreResult};

/// Vertices per page when reading.
const PAGE: usize = 500;
/// Runs whose plots are read per call (plots are the largest records).
const PLOT_RUNS: usize = 8;
/// A write batch ends at this many vertices or this many bytes of JSON, well inside the
/// server's request limit and the call time-out (a CP with its graph counts as
/// [`CP_VERTICES`]; 25 CPs a batch, as `cpmem import` writes them).
const BATCH_VERTICES: usize = 100;
const CP_VERTICES: usize = 4;
const BATCH_BYTES: usize = 1 << 20;
/// Records deleted per call by a restore that replaces.
const WIPE_BATCH: usize = 50;
/// Reads of a snapshot that a concurrent write spoiled before giving up.
const SNAPSHOT_ATTEMPTS: usize = 5;

#[derive(Debug, Deserialize, PartialEq, Eq)]
struct State {
    cps: u64,
    audit: u64,
    keys: u64,
    episodes: u64,
    runs: u64,
    other: u64,
    seq: u64,
    restoring: bool,
}

#[derive(Debug, Deserialize)]
struct Answer {
    error: Option<String>,
}

fn bad(what: &str) -> impl Fn(serde_json::Error) -> StoreError + '_ {
    move |e| StoreError::caused(format!("stored {what} unreadable"), e)
}

fn decode<T: DeserializeOwned>(doc: &str, what: &str) -> StoreResult<T> {
    serde_json::from_str(doc).map_err(bad(what))
}

impl JanusGraphStore {
    async fn state(&self) -> StoreResult<State> {
        self.call(scripts::BACKUP_STATE, json!({})).await
    }

    /// Every vertex of `label` in the namespace, page by page in `keys` order.
    async fn read_all<T: DeserializeOwned>(
        &self,
        label: &str,
        keys: (&str, Option<&str>),
        progress: &mut impl FnMut(usize),
    ) -> StoreResult<Vec<T>> {
        let mut out = Vec::new();
        let mut after: Option<(Value, Value)> = None;
        loop {
            let mut params =
                json!({ "label": label, "key": keys.0, "key2": keys.1, "limit": PAGE });
            if let Some((a, b)) = &after {
                params["after"] = a.clone();
                params["after2"] = b.clone();
            }
            let page: Vec<serde_json::Map<String, Value>> =
                self.call(scripts::BACKUP_READ, params).await?;
            let full = page.len() == PAGE;
            if let Some(last) = page.last() {
                let key =
                    |k: Option<&str>| k.and_then(|k| last.get(k)).cloned().unwrap_or_default();
                after = Some((key(Some(keys.0)), key(keys.1)));
            }
            progress(page.len());
            for row in page {
                out.push(serde_json::from_value(Value::Object(row)).map_err(bad(label))?);
            }
            if !full {
                return Ok(out);
            }
        }
    }

    async fn read_one<T: DeserializeOwned>(&self, label: &str) -> StoreResult<Option<T>> {
        let row: Option<Value> = self
            .call(scripts::BACKUP_READ, json!({ "label": label, "one": true }))
            .await?;
        row.map(|r| serde_json::from_value(r).map_err(bad(label)))
            .transpose()
    }

    async fn read_snapshot(&self, progress: &Progress) -> StoreResult<Snapshot> {
        #[derive(Deserialize)]
        struct Dead {
            cp_id: String,
            change_seq: u64,
        }
        #[derive(Deserialize)]
        struct Key {
            #[serde(flatten)]
            row: KeyRow,
            secret_hash: String,
        }
        #[derive(Deserialize)]
        struct Ep {
            #[serde(flatten)]
            row: EpisodeRow,
            import_key: Option<String>,
        }
        #[derive(Deserialize)]
        struct Reward {
            state: String,
            cp_id: String,
            n: u64,
            sum: f64,
        }
        #[derive(Deserialize)]
        struct Pins {
            pins: String,
        }
        #[derive(Deserialize)]
        struct Doc {
            doc: String,
            deactivated_us: Option<i64>,
        }
        #[derive(Deserialize)]
        struct Plot {
            run_id: String,
            plot_name: String,
            svg: String,
        }
        #[derive(Deserialize)]
        struct Counter {
            seq: u64,
        }

        let mut done = 0u64;
        let mut step = |n: usize| {
            done += n as u64;
            progress(done);
        };
        let mut s = Snapshot::default();
        let cps: Vec<PatternRow> = self.read_all("cp", ("cp_id", None), &mut step).await?;
        for row in cps {
            let change_seq = row.change_seq.unwrap_or_default();
            s.patterns.push(StoredPattern {
                change_seq,
                cp: row.decode()?,
            });
        }
        let dead: Vec<Dead> = self
            .read_all("tombstone", ("cp_id", None), &mut step)
            .await?;
        for d in dead {
            s.tombstones.push(Tombstone {
                id: uuid(&d.cp_id)?,
                change_seq: d.change_seq,
            });
        }
        let audit: Vec<AuditRow> = self
            .read_all("audit", ("audit_id", None), &mut step)
            .await?;
        s.audit = audit
            .into_iter()
            .map(AuditRow::decode)
            .collect::<StoreResult<_>>()?;
        let keys: Vec<Key> = self
            .read_all("api_key", ("key_id", None), &mut step)
            .await?;
        for k in keys {
            s.keys.push(StoredKey {
                key: k.row.decode()?,
                secret_hash: k.secret_hash,
            });
        }
        let episodes: Vec<Ep> = self
            .read_all("episode", ("episode_id", None), &mut step)
            .await?;
        for e in episodes {
            s.episodes.push(StoredEpisode {
                episode: e.row.decode()?,
                import_key: e.import_key,
            });
        }
        let rewards: Vec<Reward> = self
            .read_all("reward", ("state", Some("cp_id")), &mut step)
            .await?;
        for r in rewards {
            s.rewards.push(StoredReward {
                state: r.state,
                cp: uuid(&r.cp_id)?,
                n: r.n,
                sum: r.sum,
            });
        }
        if let Some(pins) = self.read_one::<Pins>("preload").await? {
            s.pins = decode(&pins.pins, "preload pins")?;
            step(usize::from(!s.pins.is_empty()));
        }
        let runs: Vec<Doc> = self
            .read_all("training_run", ("run_id", None), &mut step)
            .await?;
        s.runs = runs
            .iter()
            .map(|r| decode::<TrainingRun>(&r.doc, "training run"))
            .collect::<StoreResult<_>>()?;
        let ids: Vec<String> = s.runs.iter().map(|r| r.id.to_string()).collect();
        for chunk in ids.chunks(PLOT_RUNS) {
            let plots: Vec<Plot> = self
                .call(
                    scripts::BACKUP_READ,
                    json!({ "runs": chunk, "names": RUN_PLOTS }),
                )
                .await?;
            step(plots.len());
            for p in plots {
                s.plots.push(StoredPlot {
                    run: uuid(&p.run_id)?,
                    name: p.plot_name,
                    svg: p.svg,
                });
            }
        }
        let activations: Vec<Doc> = self
            .read_all("activation", ("activation_id", None), &mut step)
            .await?;
        for a in activations {
            let mut activation: Activation = decode(&a.doc, "activation")?;
            activation.deactivated_at = a.deactivated_us.map(from_micros);
            s.activations.push(activation);
        }
        s.change_counter = self
            .read_one::<Counter>("counter")
            .await?
            .map_or(0, |c| c.seq);
        Ok(s)
    }

    async fn restore_call(&self, script: &str, params: Value) -> StoreResult<Value> {
        let answer: Value = self.write(script, params).await?;
        let refused: Answer = serde_json::from_value(answer.clone()).map_err(bad("answer"))?;
        match refused.error.as_deref() {
            None => Ok(answer),
            Some("unfinished") => Err(StoreError::Conflict(
                "the namespace holds a restore that did not finish".into(),
            )),
            Some("not_empty") => Err(StoreError::Conflict("the namespace is not empty".into())),
            Some(other) => Err(StoreError::internal(format!("restore refused: {other}"))),
        }
    }
}

/// Records of one write batch, each kind in its own list as `restore_write` takes them.
#[derive(Default)]
struct Batch {
    lists: serde_json::Map<String, Value>,
    pins: Option<String>,
    records: usize,
    vertices: usize,
    bytes: usize,
}

const LISTS: &[&str] = &[
    "cps",
    "tombstones",
    "audit",
    "keys",
    "episodes",
    "rewards",
    "runs",
    "plots",
    "activations",
];

impl Batch {
    fn push(&mut self, list: &str, value: Value) {
        self.bytes += value.to_string().len();
        self.records += 1;
        self.vertices += if list == "cps" { CP_VERTICES } else { 1 };
        if let Some(Value::Array(items)) = self.lists.get_mut(list) {
            items.push(value);
        } else {
            self.lists.insert(list.into(), Value::Array(vec![value]));
        }
    }

    fn full(&self) -> bool {
        self.vertices >= BATCH_VERTICES || self.bytes >= BATCH_BYTES
    }

    fn take(&mut self) -> (Value, usize) {
        let mut params = serde_json::Map::new();
        for list in LISTS {
            params.insert(
                (*list).into(),
                self.lists.remove(*list).unwrap_or(Value::Array(Vec::new())),
            );
        }
        params.insert("pins".into(), json!(self.pins.take()));
        let records = self.records;
        *self = Batch::default();
        (Value::Object(params), records)
    }
}

/// Every record of `s` as `restore_write` stores it, in the order they are written.
fn entries(s: &Snapshot) -> StoreResult<Vec<(&'static str, Value)>> {
    let mut out = Vec::with_capacity(s.records() as usize);
    for StoredPattern { change_seq, cp } in &s.patterns {
        let c = &cp.content;
        let mut props = content_props(c)?;
        for (k, v) in [
            ("cp_id", json!(cp.id.to_string())),
            ("cp_num", json!(c.cp_num)),
            ("status", json!(cp.status.as_str())),
            ("status_reason", json!(cp.status_reason)),
            ("version", json!(cp.version)),
            ("created_us", json!(micros(cp.created_at))),
            ("updated_us", json!(micros(cp.updated_at))),
            ("episode_id", json!(cp.episode_id.map(|e| e.to_string()))),
            ("change_seq", json!(change_seq)),
        ] {
            props.insert(k.into(), v);
        }
        out.push(("cps", json!({ "props": props, "graph": graph_form(c)? })));
    }
    for t in &s.tombstones {
        out.push((
            "tombstones",
            json!({ "cp_id": t.id.to_string(), "change_seq": t.change_seq }),
        ));
    }
    for entry in &s.audit {
        out.push(("audit", audit_props(entry)));
    }
    for StoredKey { key, secret_hash } in &s.keys {
        out.push((
            "keys",
            json!({
                "key_id": key.id.to_string(),
                "name": key.name,
                "role": key.role.as_str(),
                "prefix": key.prefix,
                "secret_hash": secret_hash,
                "created_us": micros(key.created_at),
                "revoked_us": key.revoked_at.map(micros),
            }),
        ));
    }
    for StoredEpisode {
        episode: e,
        import_key,
    } in &s.episodes
    {
        let o = e.outcome.unwrap_or_default();
        out.push((
            "episodes",
            json!({
                "episode_id": e.id.to_string(),
                "participant": e.participant,
                "round": e.round,
                "condition": e.condition,
                "source": e.source,
                "import_key": import_key,
                "preload": text(&e.preload)?,
                "preload_source": e.preload_source.as_str(),
                "selection_id": e.selection_id.map(|s| s.to_string()),
                "created_us": micros(e.created_at),
                "has_outcome": e.outcome.is_some(),
                "outcome_us": e.outcome_at.map(micros),
                "time_elapsed": o.time_elapsed,
                "remaining_rocks": o.remaining_rocks,
                "victim_harm": o.victim_harm,
                "success": o.success,
                "opened_by": e.opened_by.map(|k| k.to_string()),
            }),
        ));
    }
    for r in &s.rewards {
        out.push((
            "rewards",
            json!({ "state": r.state, "cp_id": r.cp.to_string(), "n": r.n, "sum": r.sum }),
        ));
    }
    if !s.pins.is_empty() {
        out.push(("pins", json!(text(&s.pins)?)));
    }
    for run in &s.runs {
        out.push((
            "runs",
            json!({
                "run_id": run.id.to_string(),
                "status": run.status.as_str(),
                "doc": text(run)?,
                "created_us": micros(run.created_at),
            }),
        ));
    }
    for p in &s.plots {
        out.push((
            "plots",
            json!({ "run_id": p.run.to_string(), "plot_name": p.name, "svg": p.svg }),
        ));
    }
    for a in &s.activations {
        // The document as `activate` writes it; `deactivated_us` says when it ended.
        let doc = Activation {
            deactivated_at: None,
            ..a.clone()
        };
        out.push((
            "activations",
            json!({
                "activation_id": a.id.to_string(),
                "run_id": a.run_id.to_string(),
                "doc": text(&doc)?,
                "activated_us": micros(a.activated_at),
                "deactivated_us": a.deactivated_at.map(micros),
            }),
        ));
    }
    Ok(out)
}

#[async_trait]
impl BackupStore for JanusGraphStore {
    async fn snapshot(&self, progress: Progress) -> StoreResult<Snapshot> {
        for _ in 0..SNAPSHOT_ATTEMPTS {
            let before = self.state().await?;
            if before.restoring {
                return Err(StoreError::Conflict(
                    "the namespace holds a restore that did not finish".into(),
                ));
            }
            let snapshot = self.read_snapshot(&progress).await?;
            if self.state().await? == before {
                return Ok(snapshot);
            }
            tracing::info!("a write landed while the snapshot was read; reading it again");
        }
        Err(StoreError::Unavailable(format!(
            "the store changed during each of {SNAPSHOT_ATTEMPTS} reads; try again when it is quieter"
        )))
    }

    async fn contents(&self) -> StoreResult<Contents> {
        let s = self.state().await?;
        Ok(Contents {
            cps: s.cps,
            audit: s.audit,
            keys: s.keys,
            episodes: s.episodes,
            runs: s.runs,
            other: s.other,
            unfinished_restore: s.restoring,
        })
    }

    async fn restore(
        &self,
        snapshot: Arc<Snapshot>,
        replace: bool,
        progress: Progress,
    ) -> StoreResult<()> {
        let entries = entries(&snapshot)?;
        self.restore_call(scripts::RESTORE_BEGIN, json!({ "replace": replace }))
            .await?;
        if replace {
            loop {
                #[derive(Deserialize)]
                struct Wiped {
                    dropped: u64,
                }
                let answer = self
                    .restore_call(
                        scripts::RESTORE_WIPE,
                        json!({ "limit": WIPE_BATCH, "plot_names": RUN_PLOTS }),
                    )
                    .await?;
                let wiped: Wiped = serde_json::from_value(answer).map_err(bad("answer"))?;
                if wiped.dropped == 0 {
                    break;
                }
            }
        }
        let mut batch = Batch::default();
        let mut done = 0u64;
        let total = entries.len();
        for (i, (list, value)) in entries.into_iter().enumerate() {
            if list == "pins" {
                batch.records += 1;
                batch.vertices += 1;
                batch.pins = value.as_str().map(str::to_owned);
            } else {
                batch.push(list, value);
            }
            if batch.full() || i + 1 == total {
                let (params, records) = batch.take();
                self.restore_call(scripts::RESTORE_WRITE, params).await?;
                done += records as u64;
                progress(done);
            }
        }
        self.restore_call(
            scripts::RESTORE_FINISH,
            json!({ "seq": snapshot.change_counter }),
        )
        .await?;
        Ok(())
    }
}
