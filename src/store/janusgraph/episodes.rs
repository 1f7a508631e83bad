//! [`EpisodeStore`] on JanusGraph: `episode`, `preload` and `reward` vertices
//! (migration `0002_episodes`).

use async_trait::async_trait;
use serde::Deserialize;
use serde_json::{Value, json};
use uuid::Uuid;

use super::{CpRow, JanusGraphStore, audit_props, from_micros, micros, scripts};
use crate::domain::{Actor, Outcome};
use crate::store::episodes::{
    Episode, EpisodeOutcome, EpisodeStore, ImportedRound, NewEpisode, PreloadSource, RewardStat,
    RewardTable, RoundImportReport,
};
use crate::store::{AuditEntry, StoreError, StoreResult};

/// A CP of the episode changed between our read and the write: read and try again.
const OUTCOME_ATTEMPTS: usize = 5;

fn uuid_list(raw: &str, what: &str) -> StoreResult<Vec<Uuid>> {
    serde_json::from_str(raw).map_err(|_| StoreError::Internal(format!("stored {what}: bad list")))
}

#[derive(Debug, Deserialize)]
struct EpisodeRow {
    episode_id: String,
    participant: String,
    round: u32,
    condition: Option<String>,
    source: String,
    preload: String,
    preload_source: String,
    selection_id: Option<String>,
    created_us: i64,
    has_outcome: Option<bool>,
    outcome_us: Option<i64>,
    time_elapsed: Option<u32>,
    remaining_rocks: Option<u32>,
    victim_harm: Option<u32>,
    success: Option<bool>,
    #[serde(default)]
    opened_by: Option<String>,
}

impl EpisodeRow {
    fn into_episode(self) -> StoreResult<Episode> {
        let id = self.episode_id;
        let corrupt = |what: &str| StoreError::Internal(format!("stored episode {id}: bad {what}"));
        let outcome = EpisodeOutcome {
            time_elapsed: self.time_elapsed,
            remaining_rocks: self.remaining_rocks,
            victim_harm: self.victim_harm,
            success: self.success,
        };
        Ok(Episode {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            participant: self.participant,
            round: self.round,
            condition: self.condition,
            source: self.source,
            preload: uuid_list(&self.preload, "episode preload")?,
            preload_source: PreloadSource::parse(&self.preload_source)
                .ok_or_else(|| corrupt("preload_source"))?,
            selection_id: self
                .selection_id
                .as_deref()
                .map(Uuid::parse_str)
                .transpose()
                .map_err(|_| corrupt("selection"))?,
            created_at: from_micros(self.created_us),
            outcome: self.has_outcome.unwrap_or(false).then_some(outcome),
            outcome_at: self.outcome_us.map(from_micros),
            opened_by: self
                .opened_by
                .as_deref()
                .map(Uuid::parse_str)
                .transpose()
                .map_err(|_| corrupt("opened_by"))?,
        })
    }
}

impl JanusGraphStore {
    async fn episode_rows(&self, params: Value) -> StoreResult<Vec<Episode>> {
        let rows: Vec<EpisodeRow> = self.call(scripts::EPISODE_READ, params).await?;
        rows.into_iter().map(EpisodeRow::into_episode).collect()
    }

    /// One attempt at [`EpisodeStore::record_outcome`]; `Ok(None)` when a CP moved.
    async fn try_record_outcome(
        &self,
        id: Uuid,
        outcome: Outcome,
        actor: &Actor,
    ) -> StoreResult<Option<()>> {
        let rows: Vec<CpRow> = self
            .call(scripts::EPISODE_CPS, json!({ "id": id.to_string() }))
            .await?;
        let mut cps = Vec::with_capacity(rows.len());
        for row in rows {
            let mut pattern = row.into_pattern()?;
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
            let audit = AuditEntry::new(actor, "cp.outcome", pattern.id.to_string())
                .detail(json!({ "episode_id": pattern.episode_id }));
            cps.push(json!({
                "id": pattern.id.to_string(),
                "version": pattern.version,
                "content": serde_json::to_string(&pattern.content)
                    .map_err(|e| StoreError::Internal(e.to_string()))?,
                "outcome": filled,
                "audit": audit_props(&audit),
            }));
        }
        let audit = AuditEntry::new(actor, "episode.outcome", id.to_string())
            .detail(serde_json::to_value(outcome).unwrap_or_default());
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
            Some("outcome") => Err(StoreError::Conflict(format!(
                "episode {id} already has an outcome"
            ))),
            Some(other) => Err(StoreError::Internal(format!(
                "JanusGraph refused an outcome for {id}: {other}"
            ))),
        }
    }
}

#[async_trait]
impl EpisodeStore for JanusGraphStore {
    async fn create_episode(&self, new: NewEpisode, actor: &Actor) -> StoreResult<Episode> {
        let episode = new.open();
        let audit = episode.opening_audit(actor);
        let params = json!({
            "props": {
                "episode_id": episode.id.to_string(),
                "participant": episode.participant,
                "round": episode.round,
                "condition": episode.condition,
                "source": "robot",
                "preload": serde_json::to_string(&episode.preload).map_err(|e| StoreError::Internal(e.to_string()))?,
                "preload_source": episode.preload_source.as_str(),
                "selection_id": episode.selection_id.map(|s| s.to_string()),
                "created_us": micros(episode.created_at),
                "has_outcome": false,
                "opened_by": episode.opened_by.map(|k| k.to_string()),
            },
            "audit": audit_props(&audit),
        });
        let _: Value = self.write(scripts::EPISODE_CREATE, params).await?;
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
        serde_json::from_value(raw)
            .map_err(|_| StoreError::Internal("stored preload pins: bad list".into()))
    }

    async fn set_preload_pins(&self, cps: &[Uuid], actor: &Actor) -> StoreResult<()> {
        let audit = AuditEntry::new(actor, "preload.pin", "preload");
        let params = json!({
            "set": serde_json::to_string(cps).map_err(|e| StoreError::Internal(e.to_string()))?,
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
                .map_err(|_| StoreError::Internal("stored reward: bad CP id".into()))?;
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
        let audit = AuditEntry::new(actor, "study.import_outcomes", "episodes");
        #[derive(Deserialize)]
        struct Row {
            created: usize,
            already_present: usize,
        }
        let row: Row = self
            .write(
                scripts::ROUNDS_IMPORT,
                json!({ "rounds": rounds, "audit": audit_props(&audit) }),
            )
            .await?;
        Ok(RoundImportReport {
            created: row.created,
            already_present: row.already_present,
        })
    }

    async fn finished_episodes(&self) -> StoreResult<Vec<Episode>> {
        self.episode_rows(json!({ "finished": true })).await
    }
}
