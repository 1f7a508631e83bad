//! [`EpisodeStore`] on JanusGraph: `episode`, `preload` and `reward` vertices
//! (migration `0002_episodes`).

use async_trait::async_trait;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use uuid::Uuid;

use super::{JanusGraphStore, audit_props, scripts};
use crate::domain::{Actor, Episode, NewEpisode, Outcome, RewardStat, RewardTable};
use crate::store::episodes::{EpisodeStore, ImportedRound, RoundImportReport};
use crate::store::shared::codec::{micros, to_json};
use crate::store::shared::rows::{EpisodeRow, PatternRow};
use crate::store::shared::{audit, rules};

/// Rounds per transaction in an import of earlier-study outcomes.
const ROUND_IMPORT_BATCH: usize = 100;
use crate::store::{StoreError, StoreResult};

/// A CP of the episode changed between our read and the write: read and try again.
const OUTCOME_ATTEMPTS: usize = 5;

impl JanusGraphStore {
    async fn episode_rows(&self, params: Value) -> StoreResult<Vec<Episode>> {
        let rows: Vec<EpisodeRow> = self.call(scripts::EPISODE_READ, params).await?;
        rows.into_iter().map(EpisodeRow::decode).collect()
    }

    /// One attempt at [`EpisodeStore::record_outcome`]; `Ok(None)` when a CP moved.
    async fn try_record_outcome(
        &self,
        id: Uuid,
        outcome: Outcome,
        actor: &Actor,
    ) -> StoreResult<Option<()>> {
        let rows: Vec<PatternRow> = self
            .call(scripts::EPISODE_CPS, json!({ "id": id.to_string() }))
            .await?;
        let mut cps = Vec::with_capacity(rows.len());
        for row in rows {
            let mut pattern = row.decode()?;
            // A CP keeps its own ticks_lasted when it has one (as the embedded store does).
            let ticks_lasted = pattern
                .content
                .outcome
                .map_or(outcome.ticks_lasted, |o| o.ticks_lasted);
            let filled = Outcome {
                ticks_lasted,
                ..outcome
            };
            pattern.content.outcome = Some(filled);
            let audit = audit::cp_outcome(actor, &pattern, pattern.version);
            cps.push(json!({
                "id": pattern.id.to_string(),
                "version": pattern.version,
                "next_version": rules::next_version(pattern.version),
                "content": to_json(&pattern.content)?,
                "outcome": filled,
                "audit": audit_props(&audit),
            }));
        }
        let audit = audit::episode_outcome(actor, id, &outcome);
        let params = json!({
            "id": id.to_string(),
            "episode": {
                "has_outcome": true,
                "outcome_us": micros(crate::store::now()),
                "time_elapsed": outcome.time_elapsed,
                "remaining_rocks": outcome.remaining_rocks,
                "victim_harm": outcome.victim_harm,
                "success": outcome.success,
            },
            "updated_us": micros(crate::store::now()),
            "cps": cps,
            "audit": audit_props(&audit),
        });
        #[derive(Deserialize)]
        struct Answer {
            error: Option<String>,
        }
        let answer: Answer = self.write(scripts::EPISODE_OUTCOME, params).await?;
        match answer.error.as_deref() {
            None => Ok(Some(())),
            Some("moved") => Ok(None),
            Some("not_found") => Err(StoreError::NotFound),
            Some("outcome") => Err(rules::outcome_recorded(id)),
            Some(other) => Err(StoreError::internal(format!(
                "JanusGraph refused an outcome for {id}: {other}"
            ))),
        }
    }
}

#[async_trait]
impl EpisodeStore for JanusGraphStore {
    async fn create_episode(&self, new: NewEpisode, actor: &Actor) -> StoreResult<Episode> {
        let episode = new.open(crate::store::now());
        let audit = audit::episode_opened(actor, &episode);
        let params = json!({
            "props": {
                "episode_id": episode.id.to_string(),
                "participant": episode.participant,
                "round": episode.round,
                "condition": episode.condition,
                "source": "robot",
                "preload": to_json(&episode.preload)?,
                "preload_source": episode.preload_source.as_str(),
                "selection_id": episode.selection_id.map(|s| s.to_string()),
                "created_us": micros(episode.created_at),
                "has_outcome": false,
                "opened_by": episode.opened_by.map(|k| k.to_string()),
            },
            "audit": audit_props(&audit),
        });
        // Only new vertices: it need not wait behind this process's CP writes (gremlin.rs).
        let _: Value = self.write_unqueued(scripts::EPISODE_CREATE, params).await?;
        Ok(episode)
    }

    async fn get_episode(&self, id: Uuid) -> StoreResult<Option<Episode>> {
        Ok(self
            .episode_rows(json!({ "id": id.to_string() }))
            .await?
            .into_iter()
            .next())
    }

    async fn record_outcome(
        &self,
        id: Uuid,
        outcome: Outcome,
        actor: &Actor,
    ) -> StoreResult<Episode> {
        for _ in 0..OUTCOME_ATTEMPTS {
            if self.try_record_outcome(id, outcome, actor).await?.is_some() {
                return self.get_episode(id).await?.ok_or(StoreError::NotFound);
            }
        }
        Err(StoreError::Unavailable(format!(
            "the CPs of episode {id} kept changing; retry"
        )))
    }

    async fn preload_pins(&self) -> StoreResult<Vec<Uuid>> {
        let raw: Value = self.call(scripts::PRELOAD_PINS, json!({})).await?;
        serde_json::from_value(raw).map_err(|e| StoreError::caused("stored preload pins", e))
    }

    async fn set_preload_pins(&self, cps: &[Uuid], actor: &Actor) -> StoreResult<()> {
        // The script fills in the pins it replaces.
        let audit = audit::preload_pinned(actor, None);
        let params = json!({
            "set": to_json(&cps)?,
            "audit": audit_props(&audit),
        });
        let _: Value = self.write(scripts::PRELOAD_PINS, params).await?;
        Ok(())
    }

    async fn add_reward(&self, state: &str, cp: Uuid, reward: f64) -> StoreResult<RewardStat> {
        #[derive(Deserialize)]
        struct Row {
            n: u64,
            sum: f64,
        }
        let row: Row = self
            .write(
                scripts::REWARD_ADD,
                json!({ "state": state, "cp": cp.to_string(), "reward": reward }),
            )
            .await?;
        Ok(RewardStat {
            n: row.n,
            sum: row.sum,
        })
    }

    async fn reward_table(&self) -> StoreResult<RewardTable> {
        #[derive(Deserialize)]
        struct Row {
            state: String,
            cp: String,
            n: u64,
            sum: f64,
        }
        let rows: Vec<Row> = self.call(scripts::REWARD_TABLE, json!({})).await?;
        let mut table = RewardTable::new();
        for row in rows {
            let cp = Uuid::parse_str(&row.cp)
                .map_err(|e| StoreError::caused("stored reward: bad CP id", e))?;
            table.entry(row.state).or_default().insert(
                cp,
                RewardStat {
                    n: row.n,
                    sum: row.sum,
                },
            );
        }
        Ok(table)
    }

    async fn import_rounds(
        &self,
        rounds: Vec<ImportedRound>,
        actor: &Actor,
    ) -> StoreResult<RoundImportReport> {
        let now = micros(crate::store::now());
        let rounds: Vec<Value> = rounds
            .iter()
            .map(|r| {
                let o = r.outcome;
                json!({
                    "episode_id": Uuid::new_v4().to_string(),
                    "participant": r.participant,
                    "round": r.round,
                    "condition": r.condition,
                    "source": "import",
                    "import_key": format!("{}/{}/{}", r.participant, r.condition, r.round),
                    "preload": "[]",
                    "preload_source": "none",
                    "created_us": now,
                    "has_outcome": true,
                    "outcome_us": now,
                    "time_elapsed": o.time_elapsed,
                    "remaining_rocks": o.remaining_rocks,
                    "victim_harm": o.victim_harm,
                    "success": o.success,
                })
            })
            .collect();
        // One transaction per batch, as for CPs: the study's 480 rounds in one transaction
        // took up to ~25 s here (the first import after a server start), past the 15 s call
        // limit, while every other write waited behind it. Each round is all-or-nothing, and
        // a failed import re-run adds only what is missing (the import key is unique); the
        // last batch writes the audit entry, with the totals, which the script fills in.
        #[derive(Default, Serialize, Deserialize)]
        struct Counts {
            created: usize,
            already_present: usize,
        }
        let audit = audit::rounds_imported(actor, None);
        let mut batches: Vec<&[Value]> = rounds.chunks(ROUND_IMPORT_BATCH).collect();
        if batches.is_empty() {
            batches.push(&[]); // an empty import is audited too
        }
        let mut counts = Counts::default();
        for (i, batch) in batches.iter().enumerate() {
            let last = i + 1 == batches.len();
            counts = self
                .write(
                    scripts::ROUNDS_IMPORT,
                    json!({
                        "rounds": batch,
                        "before": counts,
                        "audit": last.then(|| audit_props(&audit)),
                    }),
                )
                .await?;
        }
        Ok(RoundImportReport {
            created: counts.created,
            already_present: counts.already_present,
        })
    }

    async fn finished_episodes(&self) -> StoreResult<Vec<Episode>> {
        self.episode_rows(json!({ "finished": true })).await
    }
}
