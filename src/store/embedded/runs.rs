//! `RunStore` on SQLite: runs as JSON documents, plots beside them, activations as history.

use async_trait::async_trait;
use rusqlite::{OptionalExtension, params};
use uuid::Uuid;

use super::{EmbeddedStore, insert_audit, internal, micros};
use crate::domain::{Activation, Actor, RunStatus, TrainingRun};
use crate::store::runs::RunStore;
use crate::store::{AuditEntry, Cursor, Page, PageRequest, StoreError, StoreResult};

fn decode<T: serde::de::DeserializeOwned>(doc: &str) -> StoreResult<T> {
    serde_json::from_str(doc)
        .map_err(|e| StoreError::Internal(format!("stored document unreadable: {e}")))
}

fn encode<T: serde::Serialize>(value: &T) -> StoreResult<String> {
    serde_json::to_string(value).map_err(|e| StoreError::Internal(e.to_string()))
}

fn update_run(tx: &rusqlite::Transaction<'_>, run: &TrainingRun) -> StoreResult<()> {
    let changed = tx
        .execute(
            "UPDATE training_runs SET status = ?2, doc = ?3 WHERE id = ?1",
            params![run.id.to_string(), run.status.as_str(), encode(run)?],
        )
        .map_err(internal)?;
    if changed == 0 {
        return Err(StoreError::NotFound);
    }
    Ok(())
}

#[async_trait]
impl RunStore for EmbeddedStore {
    async fn create_run(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()> {
        let run = run.clone();
        let actor = actor.clone();
        self.write(move |tx| {
            tx.execute(
                "INSERT INTO training_runs (id, status, created_us, doc) VALUES (?1, ?2, ?3, ?4)",
                params![
                    run.id.to_string(),
                    run.status.as_str(),
                    micros(run.created_at),
                    encode(&run)?
                ],
            )
            .map_err(internal)?;
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "run.request", run.id.to_string()).detail(
                    serde_json::json!({ "trigger": run.trigger, "overrides": run.overrides }),
                ),
            )
        })
        .await
    }

    async fn save_run(&self, run: &TrainingRun) -> StoreResult<()> {
        let run = run.clone();
        self.write(move |tx| update_run(tx, &run)).await
    }

    async fn get_run(&self, id: Uuid) -> StoreResult<TrainingRun> {
        self.read(move |conn| {
            let doc: Option<String> = conn
                .query_row(
                    "SELECT doc FROM training_runs WHERE id = ?1",
                    [id.to_string()],
                    |row| row.get(0),
                )
                .optional()
                .map_err(internal)?;
            decode(&doc.ok_or(StoreError::NotFound)?)
        })
        .await
    }

    async fn list_runs(&self, page: PageRequest) -> StoreResult<Page<TrainingRun>> {
        self.read(move |conn| {
            let after = page.after.as_ref().map_or(i64::MAX, |c| c.key);
            let mut stmt = conn
                .prepare_cached(
                    "SELECT seq, doc FROM training_runs WHERE seq < ?1 ORDER BY seq DESC LIMIT ?2",
                )
                .map_err(internal)?;
            let rows = stmt
                .query_map(params![after, page.limit as i64 + 1], |row| {
                    Ok((row.get::<_, i64>(0)?, row.get::<_, String>(1)?))
                })
                .map_err(internal)?
                .collect::<Result<Vec<_>, _>>()
                .map_err(internal)?;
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
                .map_err(internal)?;
            doc.as_deref().map(decode).transpose()
        })
        .await
    }

    async fn interrupt_unfinished(&self) -> StoreResult<u64> {
        self.write(move |tx| {
            let docs: Vec<String> = {
                let mut stmt = tx
                    .prepare("SELECT doc FROM training_runs WHERE status IN ('queued', 'running')")
                    .map_err(internal)?;
                stmt.query_map([], |row| row.get(0))
                    .map_err(internal)?
                    .collect::<Result<_, _>>()
                    .map_err(internal)?
            };
            for doc in &docs {
                let mut run: TrainingRun = decode(doc)?;
                run.finish(RunStatus::Failed, Some("interrupted".into()));
                update_run(tx, &run)?;
            }
            Ok(docs.len() as u64)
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
            )
            .map_err(internal)?;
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
            .optional()
            .map_err(internal)?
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
                .map_err(internal)?;
            tx.execute(
                "UPDATE selection_activations SET deactivated_us = ?1 WHERE deactivated_us IS NULL",
                [micros(activation.activated_at)],
            )
            .map_err(internal)?;
            tx.execute(
                "INSERT INTO selection_activations (id, run_id, doc, activated_us) VALUES (?1, ?2, ?3, ?4)",
                params![activation.id.to_string(), activation.run_id.to_string(), encode(&activation)?, micros(activation.activated_at)],
            )
            .map_err(internal)?;
            update_run(tx, &run)?;
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "selection.activate", run.id.to_string())
                    .detail(serde_json::json!({ "cps": activation.cps, "replaces": previous })),
            )
        })
        .await
    }

    async fn reject(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()> {
        let (run, actor) = (run.clone(), actor.clone());
        self.write(move |tx| {
            update_run(tx, &run)?;
            let reason = run.review.as_ref().and_then(|r| r.reason.clone());
            insert_audit(
                tx,
                &AuditEntry::new(&actor, "run.reject", run.id.to_string())
                    .detail(serde_json::json!({ "reason": reason })),
            )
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
                .optional()
                .map_err(internal)?;
            doc.as_deref().map(decode).transpose()
        })
        .await
    }

    async fn activation_history(&self) -> StoreResult<Vec<Activation>> {
        self.read(move |conn| {
            let mut stmt = conn
                .prepare_cached(
                    "SELECT doc, deactivated_us FROM selection_activations ORDER BY seq DESC",
                )
                .map_err(internal)?;
            let rows = stmt
                .query_map([], |row| {
                    Ok((row.get::<_, String>(0)?, row.get::<_, Option<i64>>(1)?))
                })
                .map_err(internal)?
                .collect::<Result<Vec<_>, _>>()
                .map_err(internal)?;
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
