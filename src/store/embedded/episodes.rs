//! [`EpisodeStore`] on the embedded SQLite file (tables of `0002_episodes.sql`).

use async_trait::async_trait;
use rusqlite::{Connection, OptionalExtension, Row, params};
use uuid::Uuid;

use super::{EmbeddedStore, from_micros, insert_audit, internal, load_pattern, micros, next_seq};
use crate::domain::{Actor, Outcome, Pattern};
use crate::store::episodes::{
    Episode, EpisodeOutcome, EpisodeStore, ImportedRound, NewEpisode, PreloadSource, RewardStat,
    RewardTable, RoundImportReport,
};
use crate::store::{AuditEntry, StoreError, StoreResult};

const EPISODE_COLUMNS: &str =
    "id, participant, round, condition, source, preload, preload_source, selection_id,
     created_us, has_outcome, outcome_us, time_elapsed, remaining_rocks, victim_harm, success,
     opened_by";

fn to_u32(v: Option<i64>) -> Option<u32> {
    v.and_then(|v| u32::try_from(v).ok())
}

fn episode_from_row(row: &Row<'_>) -> rusqlite::Result<StoreResult<Episode>> {
    let id: String = row.get(0)?;
    let participant: String = row.get(1)?;
    let round: i64 = row.get(2)?;
    let condition: Option<String> = row.get(3)?;
    let source: String = row.get(4)?;
    let preload: String = row.get(5)?;
    let preload_source: String = row.get(6)?;
    let selection_id: Option<String> = row.get(7)?;
    let created: i64 = row.get(8)?;
    let has_outcome: bool = row.get(9)?;
    let outcome_us: Option<i64> = row.get(10)?;
    let outcome = EpisodeOutcome {
        time_elapsed: to_u32(row.get(11)?),
        remaining_rocks: to_u32(row.get(12)?),
        victim_harm: to_u32(row.get(13)?),
        success: row.get::<_, Option<bool>>(14)?,
    };
    let opened_by: Option<String> = row.get(15)?;
    let corrupt = |what: &str| StoreError::Internal(format!("stored episode {id}: bad {what}"));
    Ok((|| {
        Ok(Episode {
            id: Uuid::parse_str(&id).map_err(|_| corrupt("id"))?,
            participant: participant.clone(),
            round: u32::try_from(round).map_err(|_| corrupt("round"))?,
            condition: condition.clone(),
            source: source.clone(),
            preload: serde_json::from_str(&preload).map_err(|_| corrupt("preload"))?,
            preload_source: PreloadSource::parse(&preload_source)
                .ok_or_else(|| corrupt("preload_source"))?,
            selection_id: selection_id
                .as_deref()
                .map(Uuid::parse_str)
                .transpose()
                .map_err(|_| corrupt("selection"))?,
            created_at: from_micros(created),
            outcome: has_outcome.then_some(outcome),
            outcome_at: outcome_us.map(from_micros),
            opened_by: opened_by
                .as_deref()
                .map(Uuid::parse_str)
                .transpose()
                .map_err(|_| corrupt("opened_by"))?,
        })
    })())
}

fn load_episode(conn: &Connection, id: Uuid) -> StoreResult<Option<Episode>> {
    conn.query_row(
        &format!("SELECT {EPISODE_COLUMNS} FROM episodes WHERE id = ?1"),
        [id.to_string()],
        episode_from_row,
    )
    .optional()
    .map_err(internal)?
    .transpose()
}

fn json<T: serde::Serialize>(value: &T) -> StoreResult<String> {
    serde_json::to_string(value).map_err(|e| StoreError::Internal(e.to_string()))
}

/// Gives a CP created in the episode the round's outcome, as a new version.
fn fill_outcome(
    tx: &rusqlite::Transaction<'_>,
    mut pattern: Pattern,
    outcome: Outcome,
    actor: &Actor,
) -> StoreResult<()> {
    let before = pattern.version;
    let ticks_lasted = pattern
        .content
        .outcome
        .map_or(outcome.ticks_lasted, |o| o.ticks_lasted);
    pattern.content.outcome = Some(Outcome {
        ticks_lasted,
        ..outcome
    });
    pattern.version += 1;
    pattern.updated_at = crate::store::now();
    let seq = next_seq(tx)?;
    tx.execute(
        "UPDATE patterns SET version = ?2, updated_us = ?3, change_seq = ?4, content = ?5 WHERE id = ?1",
        params![
            pattern.id.to_string(),
            pattern.version as i64,
            micros(pattern.updated_at),
            seq,
            json(&pattern.content)?,
        ],
    )
    .map_err(internal)?;
    insert_audit(
        tx,
        &AuditEntry::new(actor, "cp.outcome", pattern.id.to_string())
            .versions(Some(before), Some(pattern.version))
            .detail(serde_json::json!({ "episode_id": pattern.episode_id })),
    )
}

#[async_trait]
impl EpisodeStore for EmbeddedStore {
    async fn create_episode(&self, new: NewEpisode, actor: &Actor) -> StoreResult<Episode> {
        let actor = actor.clone();
        self.write(move |tx| {
            let episode = new.open();
            tx.execute(
                "INSERT INTO episodes (id, participant, round, condition, source, preload, preload_source, selection_id, created_us, opened_by)
                 VALUES (?1, ?2, ?3, ?4, 'robot', ?5, ?6, ?7, ?8, ?9)",
                params![
                    episode.id.to_string(),
                    episode.participant,
                    episode.round,
                    episode.condition,
                    json(&episode.preload)?,
                    episode.preload_source.as_str(),
                    episode.selection_id.map(|s| s.to_string()),
                    micros(episode.created_at),
                    episode.opened_by.map(|k| k.to_string()),
                ],
            )
            .map_err(internal)?;
            insert_audit(tx, &episode.opening_audit(&actor))?;
            Ok(episode)
        })
        .await
    }

    async fn get_episode(&self, id: Uuid) -> StoreResult<Option<Episode>> {
        self.read(move |conn| load_episode(conn, id)).await
    }

    async fn record_outcome(
        &self,
        id: Uuid,
        outcome: Outcome,
        actor: &Actor,
    ) -> StoreResult<Episode> {
        let actor = actor.clone();
        self.write(move |tx| {
            let episode = load_episode(tx, id)?.ok_or(StoreError::NotFound)?;
            if episode.outcome.is_some() {
                return Err(StoreError::Conflict(format!("episode {id} already has an outcome")));
            }
            tx.execute(
                "UPDATE episodes SET has_outcome = 1, outcome_us = ?2, time_elapsed = ?3, remaining_rocks = ?4,
                        victim_harm = ?5, success = ?6 WHERE id = ?1",
                params![
                    id.to_string(),
                    micros(crate::store::now()),
                    outcome.time_elapsed,
                    outcome.remaining_rocks,
                    outcome.victim_harm,
                    outcome.success,
                ],
            )
            .map_err(internal)?;
            let ids: Vec<String> = {
                let mut stmt = tx
                    .prepare_cached("SELECT id FROM patterns WHERE episode_id = ?1 ORDER BY created_us, id")
                    .map_err(internal)?;
                stmt.query_map([id.to_string()], |r| r.get(0))
                    .map_err(internal)?
                    .collect::<Result<_, _>>()
                    .map_err(internal)?
            };
            for cp in ids {
                let cp = Uuid::parse_str(&cp).map_err(|e| StoreError::Internal(e.to_string()))?;
                if let Some(pattern) = load_pattern(tx, cp)? {
                    fill_outcome(tx, pattern, outcome, &actor)?;
                }
            }
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "episode.outcome", id.to_string())
                    .detail(serde_json::to_value(outcome).unwrap_or_default()),
            )?;
            load_episode(tx, id)?.ok_or(StoreError::NotFound)
        })
        .await
    }

    async fn preload_pins(&self) -> StoreResult<Vec<Uuid>> {
        self.read(|conn| {
            let mut stmt = conn
                .prepare_cached("SELECT cp_id FROM preload_pins ORDER BY position")
                .map_err(internal)?;
            let ids: Vec<String> = stmt
                .query_map([], |r| r.get(0))
                .map_err(internal)?
                .collect::<Result<_, _>>()
                .map_err(internal)?;
            ids.iter()
                .map(|s| Uuid::parse_str(s).map_err(|e| StoreError::Internal(e.to_string())))
                .collect()
        })
        .await
    }

    async fn set_preload_pins(&self, cps: &[Uuid], actor: &Actor) -> StoreResult<()> {
        let cps = cps.to_vec();
        let actor = actor.clone();
        self.write(move |tx| {
            let before: Vec<String> = {
                let mut stmt = tx
                    .prepare_cached("SELECT cp_id FROM preload_pins ORDER BY position")
                    .map_err(internal)?;
                stmt.query_map([], |r| r.get(0))
                    .map_err(internal)?
                    .collect::<Result<_, _>>()
                    .map_err(internal)?
            };
            tx.execute("DELETE FROM preload_pins", [])
                .map_err(internal)?;
            for (position, cp) in cps.iter().enumerate() {
                tx.execute(
                    "INSERT INTO preload_pins (position, cp_id) VALUES (?1, ?2)",
                    params![position as i64, cp.to_string()],
                )
                .map_err(internal)?;
            }
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "preload.pin", "preload")
                    .detail(serde_json::json!({ "before": before, "after": cps })),
            )
        })
        .await
    }

    async fn add_reward(&self, state: &str, cp: Uuid, reward: f64) -> StoreResult<RewardStat> {
        let state = state.to_owned();
        self.write(move |tx| {
            tx.query_row(
                "INSERT INTO reward_stats (state, cp_id, n, sum) VALUES (?1, ?2, 1, ?3)
                 ON CONFLICT (state, cp_id) DO UPDATE SET n = n + 1, sum = sum + excluded.sum
                 RETURNING n, sum",
                params![state, cp.to_string(), reward],
                |r| {
                    Ok(RewardStat {
                        n: r.get::<_, i64>(0)? as u64,
                        sum: r.get(1)?,
                    })
                },
            )
            .map_err(internal)
        })
        .await
    }

    async fn reward_table(&self) -> StoreResult<RewardTable> {
        self.read(|conn| {
            let mut stmt = conn
                .prepare_cached("SELECT state, cp_id, n, sum FROM reward_stats")
                .map_err(internal)?;
            let rows = stmt
                .query_map([], |r| {
                    Ok((
                        r.get::<_, String>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, i64>(2)?,
                        r.get::<_, f64>(3)?,
                    ))
                })
                .map_err(internal)?;
            let mut table = RewardTable::new();
            for row in rows {
                let (state, cp, n, sum) = row.map_err(internal)?;
                let cp = Uuid::parse_str(&cp).map_err(|e| StoreError::Internal(e.to_string()))?;
                table
                    .entry(state)
                    .or_default()
                    .insert(cp, RewardStat { n: n as u64, sum });
            }
            Ok(table)
        })
        .await
    }

    async fn import_rounds(
        &self,
        rounds: Vec<ImportedRound>,
        actor: &Actor,
    ) -> StoreResult<RoundImportReport> {
        let actor = actor.clone();
        self.write(move |tx| {
            let mut report = RoundImportReport::default();
            let now = micros(crate::store::now());
            for round in &rounds {
                let key = format!("{}/{}/{}", round.participant, round.condition, round.round);
                let o = round.outcome;
                let inserted = tx
                    .execute(
                        "INSERT INTO episodes (id, participant, round, condition, source, import_key, preload, preload_source,
                                               created_us, has_outcome, outcome_us, time_elapsed, remaining_rocks, victim_harm, success)
                         VALUES (?1, ?2, ?3, ?4, 'import', ?5, '[]', 'none', ?6, 1, ?6, ?7, ?8, ?9, ?10)
                         ON CONFLICT (import_key) DO NOTHING",
                        params![
                            Uuid::new_v4().to_string(),
                            round.participant,
                            round.round,
                            round.condition,
                            key,
                            now,
                            o.time_elapsed,
                            o.remaining_rocks,
                            o.victim_harm,
                            o.success,
                        ],
                    )
                    .map_err(internal)?;
                if inserted == 1 {
                    report.created += 1;
                } else {
                    report.already_present += 1;
                }
            }
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "study.import_outcomes", "episodes")
                    .detail(serde_json::to_value(&report).unwrap_or_default()),
            )?;
            Ok(report)
        })
        .await
    }

    async fn finished_episodes(&self) -> StoreResult<Vec<Episode>> {
        self.read(|conn| {
            let mut stmt = conn
                .prepare_cached(&format!(
                    "SELECT {EPISODE_COLUMNS} FROM episodes WHERE has_outcome = 1 AND condition IS NOT NULL
                     ORDER BY condition, round, created_us, id"
                ))
                .map_err(internal)?;
            stmt.query_map([], episode_from_row)
                .map_err(internal)?
                .map(|r| r.map_err(internal).and_then(|e| e))
                .collect()
        })
        .await
    }
}
