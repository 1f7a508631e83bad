//! Leases: the one primitive replicas coordinate through (see [`crate::domain::Lease`]).

use async_trait::async_trait;
use chrono::{DateTime, Utc};

use super::StoreResult;
use crate::domain::Lease;

#[async_trait]
pub trait LeaseStore: Send + Sync {
    /// Gives `name` to `holder` until `until` when nobody has it, its lease ran out by
    /// `now`, or `holder` has it already (a renewal). False when another holder has it.
    /// Atomic: of two replicas asking at once, one gets it.
    async fn acquire_lease(
        &self,
        name: &str,
        holder: &str,
        now: DateTime<Utc>,
        until: DateTime<Utc>,
    ) -> StoreResult<bool>;

    /// Ends `holder`'s lease on `name` now; a no-op when someone else has it.
    async fn release_lease(&self, name: &str, holder: &str) -> StoreResult<()>;

    /// The lease on `name` as stored, run out or not.
    async fn lease(&self, name: &str) -> StoreResult<Option<Lease>>;
}
