//! What every handler can reach.

use std::sync::Arc;

use metrics_exporter_prometheus::PrometheusHandle;

use super::limits::Limits;
use crate::auth::Authenticator;
use crate::config::Settings;
use crate::jobs::Jobs;
use crate::matching::LiveMemory;
use crate::store::Store;

#[derive(Clone)]
pub struct AppState {
    pub store: Arc<dyn Store>,
    pub auth: Arc<Authenticator>,
    pub settings: Arc<Settings>,
    pub metrics: PrometheusHandle,
    /// What the tick path reads instead of the store.
    pub memory: Arc<LiveMemory>,
    /// The training queue.
    pub jobs: Jobs,
    /// Per-key and per-address budgets.
    pub limits: Arc<Limits>,
}
