//! [`AuditStore`] on SQLite: the `audit_log` table, written inside each change's transaction.

use async_trait::async_trait;
use rusqlite::{Row, ToSql, Transaction, params};

use super::EmbeddedStore;
use crate::domain::AuditEntry;
use crate::store::shared::codec::micros;
use crate::store::shared::rows::AuditRow;
use crate::store::{AuditFilter, AuditStore, Cursor, Page, PageRequest, StoreResult};

pub(super) const AUDIT_COLUMNS: &str =
    "id, at_us, actor, role, action, target, before_version, after_version, detail";

pub(super) fn audit_row(row: &Row<'_>) -> rusqlite::Result<AuditRow> {
    let version = |i| row.get::<_, Option<i64>>(i).map(|v| v.map(|v| v as u64));
    Ok(AuditRow {
        id: row.get(0)?,
        at_us: row.get(1)?,
        actor: row.get(2)?,
        role: row.get(3)?,
        action: row.get(4)?,
        target: row.get(5)?,
        before_version: version(6)?,
        after_version: version(7)?,
        detail: row.get(8)?,
    })
}

pub(super) fn insert_audit(tx: &Transaction<'_>, entry: &AuditEntry) -> StoreResult<()> {
    let row = AuditRow::encode(entry);
    tx.execute(
        &format!(
            "INSERT INTO audit_log ({AUDIT_COLUMNS}) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)"
        ),
        params![
            row.id,
            row.at_us,
            row.actor,
            row.role,
            row.action,
            row.target,
            row.before_version.map(|v| v as i64),
            row.after_version.map(|v| v as i64),
            row.detail,
        ],
    )?;
    Ok(())
}

#[async_trait]
impl AuditStore for EmbeddedStore {
    async fn append_audit(&self, entry: AuditEntry) -> StoreResult<()> {
        self.write(move |tx| insert_audit(tx, &entry)).await
    }

    async fn list_audit(
        &self,
        filter: &AuditFilter,
        page: PageRequest,
    ) -> StoreResult<Page<AuditEntry>> {
        let filter = filter.clone();
        self.read(move |conn| {
            let mut clauses: Vec<&str> = Vec::new();
            let mut values: Vec<Box<dyn ToSql>> = Vec::new();
            if let Some(target) = filter.target {
                clauses.push("target = ?");
                values.push(Box::new(target));
            }
            if let Some(action) = filter.action {
                clauses.push("action = ?");
                values.push(Box::new(action.as_str()));
            }
            if let Some(cursor) = &page.after {
                clauses.push("(at_us, id) < (?, ?)");
                values.push(Box::new(cursor.key));
                values.push(Box::new(cursor.id.clone()));
            }
            values.push(Box::new(page.limit as i64 + 1));
            let clause = if clauses.is_empty() {
                String::new()
            } else {
                format!("WHERE {}", clauses.join(" AND "))
            };
            let sql = format!(
                "SELECT {AUDIT_COLUMNS} FROM audit_log {clause} ORDER BY at_us DESC, id DESC LIMIT ?"
            );
            let mut stmt = conn.prepare_cached(&sql)?;
            let params: Vec<&dyn ToSql> = values.iter().map(|v| v.as_ref()).collect();
            let items = stmt
                .query_map(params.as_slice(), audit_row)?
                .map(|r| r?.decode())
                .collect::<StoreResult<Vec<_>>>()?;
            Ok(Page::from_overfetch(items, page.limit, |e| Cursor {
                key: micros(e.at),
                id: e.id.to_string(),
            }))
        })
        .await
    }
}
