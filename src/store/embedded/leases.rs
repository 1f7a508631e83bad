//! `LeaseStore` on SQLite: one row per lease; the conditional upsert is the atomic step.

use async_trait::async_trait;
use chrono::{DateTime, Utc};
use rusqlite::{OptionalExtension, params};

use super::EmbeddedStore;
use crate::domain::Lease;
use crate::store::StoreResult;
use crate::store::leases::LeaseStore;
use crate::store::shared::codec::{from_micros, micros};

#[async_trait]
impl LeaseStore for EmbeddedStore {
    async fn acquire_lease(
        &self,
        name: &str,
        holder: &str,
        now: DateTime<Utc>,
        until: DateTime<Utc>,
    ) -> StoreResult<bool> {
        let (name, holder) = (name.to_owned(), holder.to_owned());
        self.write(move |tx| {
            let changed = tx.execute(
                "INSERT INTO leases (name, holder, until_us) VALUES (?1, ?2, ?3)
                 ON CONFLICT (name) DO UPDATE SET holder = excluded.holder, until_us = excluded.until_us
                 WHERE leases.holder = excluded.holder OR leases.until_us <= ?4",
                params![name, holder, micros(until), micros(now)],
            )?;
            Ok(changed == 1)
        })
        .await
    }

    async fn release_lease(&self, name: &str, holder: &str) -> StoreResult<()> {
        let (name, holder) = (name.to_owned(), holder.to_owned());
        self.write(move |tx| {
            tx.execute(
                "DELETE FROM leases WHERE name = ?1 AND holder = ?2",
                params![name, holder],
            )?;
            Ok(())
        })
        .await
    }

    async fn lease(&self, name: &str) -> StoreResult<Option<Lease>> {
        let name = name.to_owned();
        self.read(move |conn| {
            Ok(conn
                .query_row(
                    "SELECT holder, until_us FROM leases WHERE name = ?1",
                    [name],
                    |row| {
                        Ok(Lease {
                            holder: row.get(0)?,
                            until: from_micros(row.get(1)?),
                        })
                    },
                )
                .optional()?)
        })
        .await
    }
}
