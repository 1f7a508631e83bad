//! A named, expiring claim that at most one replica holds at a time: which replica trains,
//! which one files a schedule period's run.

use chrono::{DateTime, Utc};

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Lease {
    pub holder: String,
    /// The holder has it until then unless it renews it; afterwards anyone may take it.
    pub until: DateTime<Utc>,
}

impl Lease {
    /// Whether `holder` has it at `now`.
    pub fn held_by(&self, holder: &str, now: DateTime<Utc>) -> bool {
        self.holder == holder && self.until > now
    }
}

/// Every lease name the service uses, so no two features share one by accident.
pub mod lease_names {
    /// Held by the replica executing a training run, renewed while it trains.
    pub const TRAINING: &str = "training";
    /// Held for the rest of a schedule period by the replica that filed its run.
    pub const SCHEDULE: &str = "schedule";

    /// Taken by whoever asks to cancel a run that another replica executes; that replica
    /// sees it at its next renewal and stops.
    pub fn cancel(run: uuid::Uuid) -> String {
        format!("cancel:{run}")
    }
}
