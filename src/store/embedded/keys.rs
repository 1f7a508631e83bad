//! [`KeyStore`] on SQLite: the `api_keys` table; secrets only as their SHA-256.

use async_trait::async_trait;
use rusqlite::{OptionalExtension, Row, Transaction, params};
use uuid::Uuid;

use super::EmbeddedStore;
use super::audit::insert_audit;
use crate::domain::{Actor, ApiKey};
use crate::store::shared::codec::micros;
use crate::store::shared::rows::KeyRow;
use crate::store::shared::{audit, rules};
use crate::store::{KeyStore, StoreError, StoreResult};

pub(super) const KEY_COLUMNS: &str = "id, name, role, prefix, created_us, revoked_us";

pub(super) fn key_row(row: &Row<'_>) -> rusqlite::Result<KeyRow> {
    Ok(KeyRow {
        id: row.get(0)?,
        name: row.get(1)?,
        role: row.get(2)?,
        prefix: row.get(3)?,
        created_us: row.get(4)?,
        revoked_us: row.get(5)?,
    })
}

/// Inside the revoking transaction, so two revocations cannot both pass the count.
fn refuse_revoking_the_last_admin(tx: &Transaction<'_>, id: Uuid) -> StoreResult<()> {
    let live_admins: i64 = tx.query_row(
        "SELECT COUNT(*) FROM api_keys WHERE role = 'admin' AND revoked_us IS NULL",
        [],
        |row| row.get(0),
    )?;
    let is_live_admin: bool = tx.query_row(
        "SELECT EXISTS(SELECT 1 FROM api_keys WHERE id = ?1 AND role = 'admin' AND revoked_us IS NULL)",
        [id.to_string()],
        |row| row.get(0),
    )?;
    if is_live_admin && live_admins <= 1 {
        return Err(rules::last_admin());
    }
    Ok(())
}

#[async_trait]
impl KeyStore for EmbeddedStore {
    async fn create_key(&self, key: &ApiKey, secret_hash: &str, actor: &Actor) -> StoreResult<()> {
        let key = key.clone();
        let secret_hash = secret_hash.to_owned();
        let actor = actor.clone();
        self.write(move |tx| {
            tx.execute(
                "INSERT INTO api_keys (id, name, role, prefix, secret_hash, created_us) VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![key.id.to_string(), key.name, key.role.as_str(), key.prefix, secret_hash, micros(key.created_at)],
            )
            .map_err(|e| match e {
                rusqlite::Error::SqliteFailure(f, _) if f.code == rusqlite::ErrorCode::ConstraintViolation => {
                    rules::key_taken()
                }
                other => other.into(),
            })?;
            insert_audit(tx, &audit::key_created(&actor, &key))
        })
        .await
    }

    async fn find_key(&self, secret_hash: &str) -> StoreResult<Option<ApiKey>> {
        let secret_hash = secret_hash.to_owned();
        self.read(move |conn| {
            conn.query_row(
                &format!("SELECT {KEY_COLUMNS} FROM api_keys WHERE secret_hash = ?1 AND revoked_us IS NULL"),
                [secret_hash],
                key_row,
            )
            .optional()?
            .map(KeyRow::decode)
            .transpose()
        })
        .await
    }

    async fn list_keys(&self) -> StoreResult<Vec<ApiKey>> {
        self.read(|conn| {
            let mut stmt = conn.prepare_cached(&format!(
                "SELECT {KEY_COLUMNS} FROM api_keys ORDER BY created_us, id"
            ))?;
            stmt.query_map([], key_row)?.map(|r| r?.decode()).collect()
        })
        .await
    }

    async fn revoke_key(&self, id: Uuid, actor: &Actor) -> StoreResult<ApiKey> {
        let actor = actor.clone();
        self.write(move |tx| {
            refuse_revoking_the_last_admin(tx, id)?;
            let now = micros(crate::store::now());
            let changed = tx.execute(
                "UPDATE api_keys SET revoked_us = ?2 WHERE id = ?1 AND revoked_us IS NULL",
                params![id.to_string(), now],
            )?;
            if changed == 0 {
                return Err(StoreError::NotFound);
            }
            let key = tx
                .query_row(
                    &format!("SELECT {KEY_COLUMNS} FROM api_keys WHERE id = ?1"),
                    [id.to_string()],
                    key_row,
                )?
                .decode()?;
            insert_audit(tx, &audit::key_revoked(&actor, id, Some(&key.name)))?;
            Ok(key)
        })
        .await
    }
}
