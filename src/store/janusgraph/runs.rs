//! [`RunStore`] on JanusGraph: `training_run` vertices holding each run as a JSON document,
//! `run_plot` vertices, `activation` vertices as the selection history (migration 0003).

use async_trait::async_trait;
use serde::Deserialize;
use serde_json::{Value, json};
use uuid::Uuid;

use super::{JanusGraphStore, audit_props, scripts};
use crate::domain::{Activation, Actor, RunStatus, TrainingRun};
use crate::store::runs::RunStore;
use crate::store::shared::audit;
use crate::store::shared::codec::{from_json as decode, from_micros, micros, to_json as encode};
use crate::store::{Cursor, Page, PageRequest, StoreError, StoreResult};

#[derive(Debug, Deserialize)]
struct RunRow {
    created_us: i64,
    run_id: String,
    doc: String,
}

#[derive(Debug, Deserialize)]
struct Answer {
    error: Option<String>,
}

impl JanusGraphStore {
    /// False only when `params.expect` was given and the stored status differs.
    ///
    /// A run's record is a vertex of its own (an audit entry too), so its writes skip this
    /// process's CP write queue: there a cancelled run's last write would wait for every import
    /// batch queued before it. Activating also closes the namespace's previous activation, a
    /// vertex other writers share, so that write takes the queue.
    async fn write_run(&self, params: Value) -> StoreResult<bool> {
        let answer: Answer = if params.get("activation").is_some() {
            self.write(scripts::RUN_WRITE, params).await?
        } else {
            self.write_unqueued(scripts::RUN_WRITE, params).await?
        };
        match answer.error.as_deref() {
            None => Ok(true),
            Some("not_found") => Err(StoreError::NotFound),
            Some("conflict") => Err(StoreError::Conflict("this run is already stored".into())),
            // save_run_if's expected status no longer holds: nothing written.
            Some("changed") => Ok(false),
            Some(other) => Err(StoreError::internal(format!("run write refused: {other}"))),
        }
    }

    async fn runs(&self, params: Value) -> StoreResult<Vec<RunRow>> {
        self.call(scripts::RUN_READ, params).await
    }

    async fn activations(&self, active: bool) -> StoreResult<Vec<Activation>> {
        #[derive(Deserialize)]
        struct Row {
            doc: String,
            deactivated_us: Option<i64>,
        }
        let rows: Vec<Row> = self
            .call(scripts::ACTIVATIONS, json!({ "active": active }))
            .await?;
        rows.into_iter()
            .map(|row| {
                let mut activation: Activation = decode(&row.doc)?;
                activation.deactivated_at = row.deactivated_us.map(from_micros);
                Ok(activation)
            })
            .collect()
    }
}

fn run_params(run: &TrainingRun) -> StoreResult<Value> {
    Ok(json!({
        "id": run.id.to_string(),
        "status": run.status.as_str(),
        "doc": encode(run)?,
        "created_us": micros(run.created_at),
    }))
}

#[async_trait]
impl RunStore for JanusGraphStore {
    async fn create_run(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()> {
        let mut params = run_params(run)?;
        params["create"] = json!(true);
        params["audit"] = audit_props(&audit::run_requested(actor, run));
        self.write_run(params).await.map(drop)
    }

    async fn save_run(&self, run: &TrainingRun) -> StoreResult<()> {
        self.write_run(run_params(run)?).await.map(drop)
    }

    async fn save_run_if(&self, run: &TrainingRun, expected: RunStatus) -> StoreResult<bool> {
        let mut params = run_params(run)?;
        params["expect"] = json!(expected.as_str());
        self.write_run(params).await
    }

    async fn unfinished_runs(&self) -> StoreResult<Vec<TrainingRun>> {
        let rows = self.runs(json!({ "unfinished": true })).await?;
        rows.iter().rev().map(|row| decode(&row.doc)).collect()
    }

    async fn get_run(&self, id: Uuid) -> StoreResult<TrainingRun> {
        let rows = self.runs(json!({ "id": id.to_string() })).await?;
        decode(&rows.first().ok_or(StoreError::NotFound)?.doc)
    }

    async fn list_runs(&self, page: PageRequest) -> StoreResult<Page<TrainingRun>> {
        let mut params = json!({ "limit": page.limit + 1 });
        if let Some(cursor) = &page.after {
            params["after_key"] = json!(cursor.key);
            params["after_id"] = json!(cursor.id);
        }
        let mut rows = self.runs(params).await?;
        let more = rows.len() > page.limit;
        rows.truncate(page.limit);
        let next_cursor = more.then(|| rows.last()).flatten().map(|row| {
            Cursor {
                key: row.created_us,
                id: row.run_id.clone(),
            }
            .encode()
        });
        let items = rows
            .iter()
            .map(|row| decode(&row.doc))
            .collect::<StoreResult<Vec<TrainingRun>>>()?;
        Ok(Page { items, next_cursor })
    }

    async fn latest_succeeded_run(&self) -> StoreResult<Option<TrainingRun>> {
        let rows = self.runs(json!({ "succeeded": true, "limit": 1 })).await?;
        rows.first().map(|row| decode(&row.doc)).transpose()
    }

    async fn save_plot(&self, run: Uuid, name: &str, svg: &str) -> StoreResult<()> {
        let _: Value = self
            .write(
                scripts::PLOT,
                json!({ "run": run.to_string(), "name": name, "svg": svg }),
            )
            .await?;
        Ok(())
    }

    async fn get_plot(&self, run: Uuid, name: &str) -> StoreResult<String> {
        let svg: Option<String> = self
            .call(
                scripts::PLOT,
                json!({ "run": run.to_string(), "name": name }),
            )
            .await?;
        svg.ok_or(StoreError::NotFound)
    }

    async fn activate(
        &self,
        activation: &Activation,
        run: &TrainingRun,
        actor: &Actor,
    ) -> StoreResult<()> {
        let mut params = run_params(run)?;
        params["activation"] = json!({
            "activation_id": activation.id.to_string(),
            "run_id": activation.run_id.to_string(),
            "doc": encode(activation)?,
            "activated_us": micros(activation.activated_at),
        });
        params["cps"] = json!(encode(&activation.cps)?);
        // The script fills in the detail: only its transaction knows what it replaces.
        params["audit"] = audit_props(&audit::selection_activated(actor, activation, None));
        self.write_run(params).await.map(drop)
    }

    async fn reject(&self, run: &TrainingRun, actor: &Actor) -> StoreResult<()> {
        let mut params = run_params(run)?;
        params["audit"] = audit_props(&audit::run_rejected(actor, run));
        self.write_run(params).await.map(drop)
    }

    async fn active_activation(&self) -> StoreResult<Option<Activation>> {
        Ok(self.activations(true).await?.into_iter().next())
    }

    async fn activation_history(&self) -> StoreResult<Vec<Activation>> {
        self.activations(false).await
    }
}
