//! Building and running the service: store, state, router, listener, shutdown.

use std::sync::{Arc, OnceLock};
use std::time::Duration;

use anyhow::Context;
use metrics_exporter_prometheus::{PrometheusBuilder, PrometheusHandle};
use secrecy::ExposeSecret;
use tokio::net::TcpListener;

use crate::api::limits::Limits;
use crate::api::{self, AppState};
use crate::auth::{self, Authenticator, Bootstrap};
use crate::config::{Settings, StoreKind};
use crate::jobs::{self, Jobs, Trainer, spawn_schedule};
use crate::matching::LiveMemory;
use crate::store::Store;
use crate::store::embedded::EmbeddedStore;
use crate::store::janusgraph::JanusGraphStore;

/// Opens the configured store and applies its migrations.
pub async fn open_store(settings: &Settings) -> anyhow::Result<Arc<dyn Store>> {
    match settings.store {
        StoreKind::Embedded => {
            let dir = settings.data_dir.clone();
            let store = tokio::task::spawn_blocking(move || EmbeddedStore::open(&dir))
                .await
                .context("opening the embedded store")??;
            tracing::info!(path = %store.path().display(), "embedded store open");
            Ok(Arc::new(store))
        }
        StoreKind::Janusgraph => {
            let jg = &settings.janusgraph;
            let store = JanusGraphStore::open(jg).await.with_context(|| {
                format!(
                    "opening the JanusGraph store at {} (is the server running? scripts/janusgraph.sh start)",
                    jg.url
                )
            })?;
            tracing::info!(url = %jg.url, namespace = store.namespace(), "JanusGraph store open");
            Ok(Arc::new(store))
        }
    }
}

/// How often the recorder folds its raw histogram samples into bounded summaries. A scrape
/// of `/metrics` does it too, but a service nobody scrapes would otherwise keep every sample
/// of every request (about 8 bytes each, for ever).
pub const METRICS_UPKEEP: Duration = Duration::from_secs(5);

/// The process-wide Prometheus recorder (the `metrics` macros need a global one), with its
/// upkeep running.
pub fn metrics_handle() -> PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE
        .get_or_init(|| {
            let recorder = PrometheusBuilder::new().build_recorder();
            let handle = recorder.handle();
            // Fails only if another recorder is installed, in which case ours stays empty.
            let _ = metrics::set_global_recorder(recorder);
            // A thread rather than a task: the recorder outlives any one runtime (tests
            // run many in one process), and the work is a short lock-and-drain.
            let upkeep = handle.clone();
            std::thread::Builder::new()
                .name("metrics-upkeep".into())
                .spawn(move || {
                    loop {
                        std::thread::sleep(METRICS_UPKEEP);
                        upkeep.run_upkeep();
                    }
                })
                .expect("spawning the metrics upkeep thread");
            handle
        })
        .clone()
}

pub struct Application {
    listener: TcpListener,
    router: axum::Router,
    state: AppState,
}

/// The trainer the service uses: the RGCN pipeline with the configured encoder model, its
/// run folders under the data directory.
fn default_trainer(settings: &Settings) -> Arc<dyn Trainer> {
    Arc::new(jobs::RgcnTrainer::new(
        settings.model_dir.clone(),
        settings.data_dir.join("runs"),
    ))
}

impl Application {
    /// Opens the store, registers the bootstrap admin key and binds the listener
    /// (port 0 picks a free one, as tests do).
    pub async fn build(settings: Settings) -> anyhow::Result<Self> {
        // Before the store: a bad key is refused at once, whatever state the store is in.
        if let Some(secret) = &settings.admin_key {
            auth::check_key_form(secret.expose_secret())?;
        }
        let store = open_store(&settings).await?;
        Self::with_store(settings, store).await
    }

    pub async fn with_store(settings: Settings, store: Arc<dyn Store>) -> anyhow::Result<Self> {
        let trainer = default_trainer(&settings);
        Self::with_parts(settings, store, trainer).await
    }

    /// Like [`Application::with_store`] with the trainer given.
    pub async fn with_parts(
        settings: Settings,
        store: Arc<dyn Store>,
        trainer: Arc<dyn Trainer>,
    ) -> anyhow::Result<Self> {
        if let Some(secret) = &settings.admin_key {
            let secret = secret.expose_secret();
            auth::check_key_form(secret)?;
            match auth::ensure_bootstrap_admin(store.as_ref(), secret)
                .await
                .context("registering CPMEM_ADMIN_KEY")?
            {
                Bootstrap::Registered => {
                    tracing::info!("CPMEM_ADMIN_KEY registered as the admin key bootstrap-admin");
                }
                Bootstrap::Live => {}
                Bootstrap::Revoked => tracing::warn!(
                    "CPMEM_ADMIN_KEY was revoked and stays revoked: it grants nothing. Unset it, \
                     or set it to a live admin key (`cpmem keys create --role admin` makes one)"
                ),
            }
        }
        let listener = TcpListener::bind(settings.bind)
            .await
            .with_context(|| format!("cannot listen on {}", settings.bind))?;
        let memory = Arc::new(LiveMemory::for_store(store.as_ref()));
        // The first load is awaited so the first tick already sees every CP.
        memory
            .refresh(store.as_ref())
            .await
            .context("loading the match index")?;
        memory.spawn_refresher(store.clone());
        let jobs = Jobs::start(
            store.clone(),
            trainer,
            settings.training.clone(),
            settings.replica_id.clone(),
        )
        .await
        .context("starting the training queue")?;
        let metrics = metrics_handle();
        // One series per process, so a scrape says which replica answered it (after the
        // recorder is installed: before it, the gauge would go nowhere).
        metrics::gauge!(
            "cpmem_replica_info",
            "replica" => settings.replica_id.clone(),
            "store" => store.backend(),
        )
        .set(1.0);
        spawn_schedule(jobs.clone());
        let state = AppState {
            memory,
            jobs,
            auth: Arc::new(Authenticator::new(store.clone(), &settings.auth)),
            limits: Arc::new(Limits::new(&settings.limits)),
            store,
            settings: Arc::new(settings),
            metrics,
        };
        let router = api::router(state.clone());
        Ok(Self {
            listener,
            router,
            state,
        })
    }

    pub fn port(&self) -> u16 {
        self.listener.local_addr().map(|a| a.port()).unwrap_or(0)
    }

    pub fn state(&self) -> &AppState {
        &self.state
    }

    /// Serves until ctrl-c or SIGTERM, then lets in-flight requests finish.
    pub async fn run_until_stopped(self) -> anyhow::Result<()> {
        tracing::info!(addr = %self.listener.local_addr()?, store = self.state.store.backend(), "cpmem listening");
        let header_timeout = Duration::from_secs(self.state.settings.limits.header_timeout_secs);
        api::server::serve(
            self.listener,
            self.router,
            header_timeout,
            shutdown_signal(),
        )
        .await;
        tracing::info!("cpmem stopped");
        Ok(())
    }
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut signal) => {
                signal.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {},
        () = terminate => {},
    }
    tracing::info!("shutdown signal received; finishing in-flight requests");
}
