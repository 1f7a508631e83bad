//! [`EpisodeStore`] on the embedded SQLite file (tables of `0002_episodes.sql`).

use async_trait::async_trait;
use rusqlite::{Connection, OptionalExtension, Row, params};
use uuid::Uuid;

use super::EmbeddedStore;
use super::audit::insert_audit;
use super::patterns::{load_pattern, next_seq};
use crate::domain::{Actor, Episode, NewEpisode, Outcome, Pattern, RewardStat, RewardTable};
use crate::store::episodes::{EpisodeStore, ImportedRound, RoundImportReport};
use crate::store::shared::codec::{micros, to_json};
use crate::store::shared::rows::EpisodeRow;
use crate::store::shared::{audit, rules};
use crate::store::{StoreError, StoreResult};

pub(super) const EPISODE_COLUMNS: &str =
    "id, participant, round, condition, source, preload, preload_source, selection_id,
     created_us, has_outcome, outcome_us, time_elapsed, remaining_rocks, victim_harm, success,
     opened_by";

/// Reads the [`EPISODE_COLUMNS`].
pub(super) fn episode_row(row: &Row<'_>) -> rusqlite::Result<EpisodeRow> {
    Ok(EpisodeRow {
        id: row.get(0)?,
        participant: row.get(1)?,
        round: row.get(2)?,
        condition: row.get(3)?,
        source: row.get(4)?,
        preload: row.get(5)?,
        preload_source: row.get(6)?,
        selection_id: row.get(7)?,
        created_us: row.get(8)?,
        has_outcome: row.get(9)?,
        outcome_us: row.get(10)?,
        time_elapsed: row.get(11)?,
        remaining_rocks: row.get(12)?,
        victim_harm: row.get(13)?,
        success: row.get(14)?,
        opened_by: row.get(15)?,
    })
}

fn load_episode(conn: &Connection, id: Uuid) -> StoreResult<Option<Episode>> {
    conn.query_row(
        &format!("SELECT {EPISODE_COLUMNS} FROM episodes WHERE id = ?1"),
        [id.to_string()],
        episode_row,
    )
    .optional()?
    .map(EpisodeRow::decode)
    .transpose()
}

/// Gives a CP created in the episode the round's outcome, as a new version.
fn fill_outcome(
    tx: &rusqlite::Transaction<'_>,
    mut pattern: Pattern,
    outcome: Outcome,
    actor: &Actor,
) -> StoreResult<()> {
    let before = pattern.version;
    let audit = audit::cp_outcome(actor, &pattern, before);
    let ticks_lasted = pattern
        .content
        .outcome
        .map_or(outcome.ticks_lasted, |o| o.ticks_lasted);
    pattern.content.outcome = Some(Outcome {
        ticks_lasted,
        ..outcome
    });
    pattern.version = rules::next_version(before);
    pattern.updated_at = crate::store::now();
    let seq = next_seq(tx)?;
    tx.execute(
        "UPDATE patterns SET version = ?2, updated_us = ?3, change_seq = ?4, content = ?5 WHERE id = ?1",
        params![
            pattern.id.to_string(),
            pattern.version as i64,
            micros(pattern.updated_at),
            seq,
            to_json(&pattern.content)?,
        ],
    )
    ?;
    insert_audit(tx, &audit)
}

#[async_trait]
impl EpisodeStore for EmbeddedStore {
    async fn create_episode(&self, new: NewEpisode, actor: &Actor) -> StoreResult<Episode> {
        let actor = actor.clone();
        self.write(move |tx| {
            let episode = new.open(crate::store::now());
            tx.execute(
                "INSERT INTO episodes (id, participant, round, condition, source, preload, preload_source, selection_id, created_us, opened_by)
                 VALUES (?1, ?2, ?3, ?4, 'robot', ?5, ?6, ?7, ?8, ?9)",
                params![
                    episode.id.to_string(),
                    episode.participant,
                    episode.round,
                    episode.condition,
                    to_json(&episode.preload)?,
                    episode.preload_source.as_str(),
                    episode.selection_id.map(|s| s.to_string()),
                    micros(episode.created_at),
                    episode.opened_by.map(|k| k.to_string()),
                ],
            )
            ?;
            insert_audit(tx, &audit::episode_opened(&actor, &episode))?;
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
                return Err(rules::outcome_recorded(id));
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
            ?;
            let ids: Vec<String> = {
                let mut stmt = tx
                    .prepare_cached("SELECT id FROM patterns WHERE episode_id = ?1 ORDER BY created_us, id")
                    ?;
                stmt.query_map([id.to_string()], |r| r.get(0))
                    ?
                    .collect::<Result<_, _>>()
                    ?
            };
            for cp in ids {
                if let Some(pattern) = load_pattern(tx, Uuid::parse_str(&cp)?)? {
                    fill_outcome(tx, pattern, outcome, &actor)?;
                }
            }
            insert_audit(tx, &audit::episode_outcome(&actor, id, &outcome))?;
            load_episode(tx, id)?.ok_or(StoreError::NotFound)
        })
        .await
    }

    async fn preload_pins(&self) -> StoreResult<Vec<Uuid>> {
        self.read(|conn| {
            let mut stmt =
                conn.prepare_cached("SELECT cp_id FROM preload_pins ORDER BY position")?;
            let ids: Vec<String> = stmt
                .query_map([], |r| r.get(0))?
                .collect::<Result<_, _>>()?;
            Ok(ids
                .iter()
                .map(|s| Uuid::parse_str(s))
                .collect::<Result<_, _>>()?)
        })
        .await
    }

    async fn set_preload_pins(&self, cps: &[Uuid], actor: &Actor) -> StoreResult<()> {
        let cps = cps.to_vec();
        let actor = actor.clone();
        self.write(move |tx| {
            let before: Vec<Uuid> = {
                let mut stmt =
                    tx.prepare_cached("SELECT cp_id FROM preload_pins ORDER BY position")?;
                stmt.query_map([], |r| r.get::<_, String>(0))?
                    .map(|id| Ok(Uuid::parse_str(&id?)?))
                    .collect::<StoreResult<_>>()?
            };
            tx.execute("DELETE FROM preload_pins", [])?;
            for (position, cp) in cps.iter().enumerate() {
                tx.execute(
                    "INSERT INTO preload_pins (position, cp_id) VALUES (?1, ?2)",
                    params![position as i64, cp.to_string()],
                )?;
            }
            insert_audit(tx, &audit::preload_pinned(&actor, Some((&before, &cps))))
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
            .map_err(StoreError::from)
        })
        .await
    }

    async fn reward_table(&self) -> StoreResult<RewardTable> {
        self.read(|conn| {
            let mut stmt = conn.prepare_cached("SELECT state, cp_id, n, sum FROM reward_stats")?;
            let rows = stmt.query_map([], |r| {
                Ok((
                    r.get::<_, String>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, i64>(2)?,
                    r.get::<_, f64>(3)?,
                ))
            })?;
            let mut table = RewardTable::new();
            for row in rows {
                let (state, cp, n, sum) = row?;
                let cp = Uuid::parse_str(&cp)?;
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
                    ?;
                if inserted == 1 {
                    report.created += 1;
                } else {
                    report.already_present += 1;
                }
            }
            insert_audit(tx, &audit::rounds_imported(&actor, Some(&report)))?;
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
                ?;
            stmt.query_map([], episode_row)?.map(|r| r?.decode()).collect()
        })
        .await
    }
}
