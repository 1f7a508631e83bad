//! Persistence behind one abstraction, with two implementations: `embedded`
//! (SQLite, the zero-set-up default) and `janusgraph` (Gremlin over WebSocket).
//! Both run the same conformance suite (`tests/store_contract.rs`).
//!
//! Every write takes the [`Actor`] that makes it and records an audit entry in the
//! same transaction, so the log never misses or invents a change.

pub mod backup;
pub mod embedded;
pub mod episodes;
pub mod janusgraph;
pub mod leases;
pub mod page;
pub mod runs;
mod shared;

use async_trait::async_trait;
use chrono::{DateTime, SubsecRound, Utc};
use serde::Serialize;
use utoipa::ToSchema;
use uuid::Uuid;

use crate::domain::{Actor, ApiKey, AuditAction, AuditEntry, Pattern, PatternContent, Status};

/// The current time at the precision every store keeps (microseconds), so that what a
/// write returns equals what a later read gives.
pub fn now() -> DateTime<Utc> {
    Utc::now().trunc_subsecs(6)
}

/// A new CP as every store first records it: a fresh id, active, version 1, made now.
pub fn new_pattern(content: PatternContent, episode_id: Option<Uuid>, status: Status) -> Pattern {
    let now = now();
    Pattern {
        id: Uuid::new_v4(),
        status,
        status_reason: None,
        version: 1,
        created_at: now,
        updated_at: now,
        episode_id,
        content,
    }
}

pub use page::{Cursor, CursorError, Page, PageRequest};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("not found")]
    NotFound,
    /// The caller's `If-Match` version is stale.
    #[error("version {expected} is stale; the current version is {current}")]
    VersionConflict { expected: u64, current: u64 },
    /// A uniqueness rule was hit (e.g. a `cp_num` already stored).
    #[error("{0}")]
    Conflict(String),
    /// The backend cannot be reached right now and nothing was written; the client may retry.
    #[error("store unavailable: {0}")]
    Unavailable(String),
    /// A write was sent but its answer never came (the connection dropped, the server
    /// stopped): it may or may not have been applied.
    #[error("store stopped answering, the write may or may not have been applied: {0}")]
    OutcomeUnknown(String),
    /// Something the caller cannot fix: the backend failed, or a stored value does not
    /// decode. `source` is the error behind it, when there is one.
    #[error("store failure: {message}")]
    Internal {
        message: String,
        #[source]
        source: Option<Box<dyn std::error::Error + Send + Sync>>,
    },
}

impl StoreError {
    pub fn internal(message: impl Into<String>) -> Self {
        Self::Internal {
            message: message.into(),
            source: None,
        }
    }

    /// What failed (`message`) and why (`source`).
    pub fn caused(
        message: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Self::Internal {
            message: message.into(),
            source: Some(Box::new(source)),
        }
    }

    /// The message with every cause after it, for a log line.
    pub fn with_causes(&self) -> String {
        let mut text = self.to_string();
        let mut cause = std::error::Error::source(self);
        while let Some(e) = cause {
            text.push_str(": ");
            text.push_str(&e.to_string());
            cause = e.source();
        }
        text
    }
}

impl From<serde_json::Error> for StoreError {
    fn from(e: serde_json::Error) -> Self {
        Self::caused("JSON", e)
    }
}

impl From<uuid::Error> for StoreError {
    fn from(e: uuid::Error) -> Self {
        Self::caused("stored id", e)
    }
}

impl From<tokio::task::JoinError> for StoreError {
    fn from(e: tokio::task::JoinError) -> Self {
        Self::caused("store task failed", e)
    }
}

pub type StoreResult<T> = Result<T, StoreError>;

/// Which CPs a listing returns; all given filters must match.
#[derive(Debug, Clone, Default)]
pub struct PatternFilter {
    pub status: Option<Status>,
    pub participant: Option<String>,
    pub round: Option<u32>,
    pub cp_num: Option<u32>,
    pub episode_id: Option<Uuid>,
    /// Case- and bracket-insensitive substring of the name, situation or actions.
    pub text: Option<String>,
}

/// What an import did: CPs whose `cp_num` was already stored are left alone.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, ToSchema)]
pub struct ImportReport {
    pub created: usize,
    pub already_present: usize,
}

/// One entry of the change feed that keeps in-memory indexes current.
#[derive(Debug, Clone)]
pub struct Change {
    pub seq: u64,
    pub id: Uuid,
    /// The CP as it is now; `None` once deleted.
    pub pattern: Option<Pattern>,
}

#[derive(Debug, Clone, Default)]
pub struct ChangeSet {
    /// The highest sequence number the store has handed out.
    pub latest: u64,
    /// Changes after the requested sequence, oldest first, one per CP.
    pub changes: Vec<Change>,
}

#[derive(Debug, Clone, Default)]
pub struct AuditFilter {
    pub target: Option<String>,
    pub action: Option<AuditAction>,
    /// The key name that acted.
    pub actor: Option<String>,
    /// Entries at or after this instant.
    pub from: Option<DateTime<Utc>>,
    /// Entries before this instant.
    pub to: Option<DateTime<Utc>>,
}

#[async_trait]
pub trait PatternStore: Send + Sync {
    async fn create_pattern(
        &self,
        content: PatternContent,
        episode_id: Option<Uuid>,
        actor: &Actor,
    ) -> StoreResult<Pattern> {
        self.create_pattern_as(content, episode_id, Status::Active, actor)
            .await
    }

    /// As [`PatternStore::create_pattern`], in the status it starts in (a robot's CP may
    /// wait for an operator: `pending`).
    async fn create_pattern_as(
        &self,
        content: PatternContent,
        episode_id: Option<Uuid>,
        status: Status,
        actor: &Actor,
    ) -> StoreResult<Pattern>;

    /// Stores each CP whose `cp_num` is not stored yet; each CP is all-or-nothing.
    async fn import_patterns(
        &self,
        contents: Vec<PatternContent>,
        actor: &Actor,
    ) -> StoreResult<ImportReport>;

    async fn get_pattern(&self, id: Uuid) -> StoreResult<Option<Pattern>>;

    /// Oldest first (by creation time, then id).
    async fn list_patterns(
        &self,
        filter: &PatternFilter,
        page: PageRequest,
    ) -> StoreResult<Page<Pattern>>;

    async fn count_patterns(&self, filter: &PatternFilter) -> StoreResult<u64>;

    /// Replaces the content if the stored version is `expected_version`.
    async fn update_pattern(
        &self,
        id: Uuid,
        expected_version: u64,
        content: PatternContent,
        actor: &Actor,
    ) -> StoreResult<Pattern>;

    async fn set_status(
        &self,
        id: Uuid,
        status: Status,
        reason: &str,
        actor: &Actor,
    ) -> StoreResult<Pattern>;

    async fn delete_pattern(&self, id: Uuid, actor: &Actor) -> StoreResult<()>;

    /// The change feed: every CP created, changed or deleted after `after`.
    async fn changes_since(&self, after: u64) -> StoreResult<ChangeSet> {
        self.changes_between(after, None).await
    }

    /// The change feed after `after` and up to `upto` (to the latest when `None`); `latest`
    /// is the counter either way.
    async fn changes_between(&self, after: u64, upto: Option<u64>) -> StoreResult<ChangeSet>;
}

/// Every CP the filter matches, oldest first, read page by page (the training run and
/// `cpmem train` read all active CPs).
pub async fn all_patterns(
    store: &dyn PatternStore,
    filter: &PatternFilter,
) -> StoreResult<Vec<Pattern>> {
    let mut page = PageRequest::first(page::MAX_PAGE);
    let mut patterns = Vec::new();
    loop {
        let batch = store.list_patterns(filter, page.clone()).await?;
        patterns.extend(batch.items);
        let Some(next) = batch.next_cursor else {
            return Ok(patterns);
        };
        page.after =
            Some(Cursor::decode(&next).map_err(|e| StoreError::caused("a listing's cursor", e))?);
    }
}

#[async_trait]
pub trait AuditStore: Send + Sync {
    /// For changes that are not a CP write (those record their own entry).
    async fn append_audit(&self, entry: AuditEntry) -> StoreResult<()>;

    /// Newest first.
    async fn list_audit(
        &self,
        filter: &AuditFilter,
        page: PageRequest,
    ) -> StoreResult<Page<AuditEntry>>;
}

#[async_trait]
pub trait KeyStore: Send + Sync {
    async fn create_key(&self, key: &ApiKey, secret_hash: &str, actor: &Actor) -> StoreResult<()>;

    /// The live (not revoked) key with this hash.
    async fn find_key(&self, secret_hash: &str) -> StoreResult<Option<ApiKey>>;

    async fn list_keys(&self) -> StoreResult<Vec<ApiKey>>;

    /// Revokes a key; `NotFound` when there is no live key with this id.
    async fn revoke_key(&self, id: Uuid, actor: &Actor) -> StoreResult<ApiKey>;
}

/// Everything the service keeps, in one backend.
#[async_trait]
pub trait Store:
    PatternStore
    + AuditStore
    + KeyStore
    + episodes::EpisodeStore
    + runs::RunStore
    + backup::BackupStore
    + leases::LeaseStore
{
    /// Which backend this is (`embedded`, `janusgraph`), for `/ready` and logs.
    fn backend(&self) -> &'static str;

    /// Whether other cpmem processes may use this store at the same time (JanusGraph).
    /// When not, nothing another process started can still be running.
    fn shared(&self) -> bool;

    /// Cheap round trip proving the backend answers.
    async fn ping(&self) -> StoreResult<()>;
}
