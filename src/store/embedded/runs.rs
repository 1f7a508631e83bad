//! `RunStore` on SQLite: runs as JSON documents, plots beside them, activations as history.

use async_trait::async_trait;
use rusqlite::{OptionalExtension, params};
use uuid::Uuid;

use super::EmbeddedStore;
use super::audit::insert_audit;
use crate::domain::{Activation, Actor, RunStatus, TrainingRun};
use crate::store::runs::RunStore;
use crate::store::shared::audit;
use crate::store::shared::codec::{from_json as decode, micros, to_json as encode};
use crate::store::{Cursor, Page, PageRequest, StoreError, StoreResult};

fn update_run(tx: &rusqlite::Transaction<'_>, run: &TrainingRun) -> StoreResult<()> {
    let changed = tx.execute(
        "UPDATE training_runs SET status = ?2, doc = ?3 WHERE id = ?1",
        params![run.id.to_string(), run.status.as_str(), encode(run)?],
    )?;
    if changed == 0 {
        return Err(StoreError::NotFound);
    }
    Ok(())
}

pub(super) fn insert_run(tx: &rusqlite::Transaction<'_>, run: &TrainingRun) -> StoreResult<()> {
    tx.execute(
        "INSERT INTO training_runs (id, status, created_us, doc) VALUES (?1, ?2, ?3, ?4)",
        params![
            run.id.to_string(),
            run.status.as_str(),
            micros(run.created_at),
            encode(run)?
        ],
    )?;
    Ok(())
}

#[async_trait]
impl RunStore for EmbeddedStore {
    async fn create_run(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()> {
        let run = run.clone();
        let actor = actor.clone();
        self.write(move |tx| {
            insert_run(tx, &run)?;
            insert_audit(tx, &audit::run_requested(&actor, &run))
        })
        .await
    }

    async fn save_run(&self, run: &TrainingRun) -> StoreResult<()> {
        let run = run.clone();
        self.write(move |tx| update_run(tx, &run)).await
    }

    async fn save_run_if(&self, run: &TrainingRun, expected: RunStatus) -> StoreResult<bool> {
        let run = run.clone();
        self.write(move |tx| {
            let changed = tx.execute(
                "UPDATE training_runs SET status = ?2, doc = ?3 WHERE id = ?1 AND status = ?4",
                params![
                    run.id.to_string(),
                    run.status.as_str(),
                    encode(&run)?,
                    expected.as_str()
                ],
            )?;
            Ok(changed == 1)
        })
        .await
    }

    async fn unfinished_runs(&self) -> StoreResult<Vec<TrainingRun>> {
        self.read(move |conn| {
            let mut stmt = conn.prepare(
                "SELECT doc FROM training_runs WHERE status IN ('queued', 'running')
                 ORDER BY created_us, id",
            )?;
            let docs: Vec<String> = stmt
                .query_map([], |row| row.get(0))?
                .collect::<Result<_, _>>()?;
            docs.iter().map(|doc| decode(doc)).collect()
        })
        .await
    }

    async fn get_run(&self, id: Uuid) -> StoreResult<TrainingRun> {
        self.read(move |conn| {
            let doc: Option<String> = conn
                .query_row(
                    "SELECT doc FROM training_runs WHERE id = ?1",
                    [id.to_string()],
                    |row| row.get(0),
                )
                .optional()?;
            decode(&doc.ok_or(StoreError::NotFound)?)
        })
        .await
    }

    async fn list_runs(&self, page: PageRequest) -> StoreResult<Page<TrainingRun>> {
        self.read(move |conn| {
            let after = page.after.as_ref().map_or(i64::MAX, |c| c.key);
            let mut stmt = conn.prepare_cached(
                "SELECT seq, doc FROM training_runs WHERE seq < ?1 ORDER BY seq DESC LIMIT ?2",
            )?;
            let rows = stmt
                .query_map(params![after, page.limit as i64 + 1], |row| {
                    Ok((row.get::<_, i64>(0)?, row.get::<_, String>(1)?))
                })?
                .collect::<Result<Vec<_>, _>>()?;
            let more = rows.len() > page.limit;
            let rows = &rows[..rows.len().min(page.limit)];
            let items = rows
                .iter()
                .map(|(_, doc)| decode(doc))
                .collect::<StoreResult<Vec<TrainingRun>>>()?;
            let next_cursor = more
                .then(|| rows.last().map(|(seq, doc)| (seq, doc)))
                .flatten()
                .zip(items.last())
                .map(|((seq, _), run)| {
                    Cursor {
                        key: *seq,
                        id: run.id.to_string(),
                    }
                    .encode()
                });
            Ok(Page { items, next_cursor })
        })
        .await
    }

    async fn latest_succeeded_run(&self) -> StoreResult<Option<TrainingRun>> {
        self.read(move |conn| {
            let doc: Option<String> = conn
                .query_row(
                    "SELECT doc FROM training_runs WHERE status = 'succeeded' ORDER BY seq DESC LIMIT 1",
                    [],
                    |row| row.get(0),
                )
                .optional()
                ?;
            doc.as_deref().map(decode).transpose()
        })
        .await
    }

    async fn save_plot(&self, run: Uuid, name: &str, svg: &str) -> StoreResult<()> {
        let (name, svg) = (name.to_owned(), svg.to_owned());
        self.write(move |tx| {
            tx.execute(
                "INSERT INTO training_run_plots (run_id, name, svg) VALUES (?1, ?2, ?3)
                 ON CONFLICT (run_id, name) DO UPDATE SET svg = excluded.svg",
                params![run.to_string(), name, svg],
            )?;
            Ok(())
        })
        .await
    }

    async fn get_plot(&self, run: Uuid, name: &str) -> StoreResult<String> {
        let name = name.to_owned();
        self.read(move |conn| {
            conn.query_row(
                "SELECT svg FROM training_run_plots WHERE run_id = ?1 AND name = ?2",
                params![run.to_string(), name],
                |row| row.get(0),
            )
            .optional()?
            .ok_or(StoreError::NotFound)
        })
        .await
    }

    async fn activate(
        &self,
        activation: &Activation,
        run: &TrainingRun,
        actor: &Actor,
    ) -> StoreResult<()> {
        let (activation, run, actor) = (activation.clone(), run.clone(), actor.clone());
        self.write(move |tx| {
            let previous: Option<String> = tx
                .query_row("SELECT id FROM selection_activations WHERE deactivated_us IS NULL", [], |row| row.get(0))
                .optional()
                ?;
            tx.execute(
                "UPDATE selection_activations SET deactivated_us = ?1 WHERE deactivated_us IS NULL",
                [micros(activation.activated_at)],
            )
            ?;
            tx.execute(
                "INSERT INTO selection_activations (id, run_id, doc, activated_us) VALUES (?1, ?2, ?3, ?4)",
                params![activation.id.to_string(), activation.run_id.to_string(), encode(&activation)?, micros(activation.activated_at)],
            )
            ?;
            update_run(tx, &run)?;
            insert_audit(
                tx,
                &audit::selection_activated(&actor, &activation, Some(previous.as_deref())),
            )
        })
        .await
    }

    async fn reject(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()> {
        let (run, actor) = (run.clone(), actor.clone());
        self.write(move |tx| {
            update_run(tx, &run)?;
            insert_audit(tx, &audit::run_rejected(&actor, &run))
        })
        .await
    }

    async fn active_activation(&self) -> StoreResult<Option<Activation>> {
        self.read(move |conn| {
            let doc: Option<String> = conn
                .query_row(
                    "SELECT doc FROM selection_activations WHERE deactivated_us IS NULL",
                    [],
                    |row| row.get(0),
                )
                .optional()?;
            doc.as_deref().map(decode).transpose()
        })
        .await
    }

    async fn activation_history(&self) -> StoreResult<Vec<Activation>> {
        self.read(move |conn| {
            let mut stmt = conn.prepare_cached(
                "SELECT doc, deactivated_us FROM selection_activations ORDER BY seq DESC",
            )?;
            let rows = stmt
                .query_map([], |row| {
                    Ok((row.get::<_, String>(0)?, row.get::<_, Option<i64>>(1)?))
                })?
                .collect::<Result<Vec<_>, _>>()?;
            rows.iter()
                .map(|(doc, deactivated)| {
                    let mut activation: Activation = decode(doc)?;
                    activation.deactivated_at =
                        deactivated.and_then(chrono::DateTime::from_timestamp_micros);
                    Ok(activation)
                })
                .collect()
        })
        .await
    }
}
