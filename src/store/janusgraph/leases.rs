//! [`LeaseStore`] on JanusGraph: one `lease` vertex per name (migration 0005).

use async_trait::async_trait;
use chrono::{DateTime, Utc};
use serde::Deserialize;
use serde_json::json;

use super::{JanusGraphStore, scripts};
use crate::domain::Lease;
use crate::store::StoreResult;
use crate::store::leases::LeaseStore;
use crate::store::shared::codec::{from_micros, micros};

#[async_trait]
impl LeaseStore for JanusGraphStore {
    async fn acquire_lease(
        &self,
        name: &str,
        holder: &str,
        now: DateTime<Utc>,
        until: DateTime<Utc>,
    ) -> StoreResult<bool> {
        #[derive(Deserialize)]
        struct Answer {
            held: bool,
        }
        let params = json!({
            "name": name, "holder": holder, "now_us": micros(now), "until_us": micros(until),
        });
        let answer: Answer = self.write_unqueued(scripts::LEASE_ACQUIRE, params).await?;
        Ok(answer.held)
    }

    async fn release_lease(&self, name: &str, holder: &str) -> StoreResult<()> {
        let _: serde_json::Value = self
            .write_unqueued(
                scripts::LEASE_RELEASE,
                json!({ "name": name, "holder": holder }),
            )
            .await?;
        Ok(())
    }

    async fn lease(&self, name: &str) -> StoreResult<Option<Lease>> {
        #[derive(Deserialize)]
        struct Row {
            holder: String,
            until_us: i64,
        }
        let row: Option<Row> = self
            .call(scripts::LEASE_READ, json!({ "name": name }))
            .await?;
        Ok(row.map(|row| Lease {
            holder: row.holder,
            until: from_micros(row.until_us),
        }))
    }
}
