//! Service benchmarks: study import throughput, and `GET /v1/cps/{id}` latency over HTTP.
//!
//! `cargo bench --bench api` (release). The store is the one `CPMEM_STORE` names
//! (embedded by default; `janusgraph` with `CPMEM_JANUSGRAPH_URL`), so both are measured
//! by the same code.

use std::time::{Duration, Instant};

use cpmem::config::Settings;
use cpmem::domain::{Actor, Role};
use cpmem::importer;
use cpmem::startup::{Application, open_store};

/// The study's CP export, in the folder `CPMEM_STUDY_DATA` names.
fn study_file() -> Result<std::path::PathBuf, cpmem::config::StudyDataMissing> {
    let dir = cpmem::config::study_data_dir();
    cpmem::config::study_file(&dir, cpmem::config::STUDY_CPS)
}
const GETS: usize = 5_000;
const IMPORT_ROUNDS: usize = 5;

fn settings(dir: &std::path::Path) -> Settings {
    let mut env = vec![
        ("bind", "127.0.0.1:0".to_owned()),
        ("data_dir", dir.display().to_string()),
        ("log", "off".to_owned()),
        // A benchmark is a client far over any per-key budget.
        ("limits.key_rate", "0".to_owned()),
        ("limits.robot_rate", "0".to_owned()),
    ];
    for (var, key) in [
        ("CPMEM_STORE", "store"),
        ("CPMEM_JANUSGRAPH_URL", "janusgraph.url"),
    ] {
        if let Ok(value) = std::env::var(var) {
            env.push((key, value));
        }
    }
    // On JanusGraph a fresh namespace is the fresh store each round needs.
    env.push((
        "janusgraph.namespace",
        format!("bench-{}", uuid::Uuid::new_v4().simple()),
    ));
    Settings::from_layers(None, &env, &[]).expect("valid settings")
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    let bytes = std::fs::read(study_file()?)?;

    // Import: a fresh store per round, so every round writes all 209 CPs.
    let mut rates = Vec::new();
    let mut backend = "";
    for _ in 0..IMPORT_ROUNDS {
        let dir = tempfile::tempdir()?;
        let store = open_store(&settings(dir.path())).await?;
        backend = store.backend();
        let parsed = importer::parse_study(&bytes)?;
        let started = Instant::now();
        let summary = importer::store_parsed(store.as_ref(), parsed, &Actor::cli(), |_| {}).await?;
        let seconds = started.elapsed().as_secs_f64();
        assert_eq!(summary.created, 209, "a fresh store takes every CP");
        rates.push(summary.created as f64 / seconds);
    }
    rates.sort_by(f64::total_cmp);
    println!(
        "import ({backend}): median {:.0} CPs/s over {IMPORT_ROUNDS} fresh stores (min {:.0}, max {:.0})",
        rates[rates.len() / 2],
        rates[0],
        rates[rates.len() - 1]
    );

    // Reads over HTTP on loopback, one client, sequential: per-request latency.
    let dir = tempfile::tempdir()?;
    let settings = settings(dir.path());
    let store = open_store(&settings).await?;
    importer::store_parsed(
        store.as_ref(),
        importer::parse_study(&bytes)?,
        &Actor::cli(),
        |_| {},
    )
    .await?;
    let (_, secret) =
        cpmem::auth::create_key(store.as_ref(), "bench", Role::Operator, &Actor::cli()).await?;
    let ids: Vec<_> = store
        .list_patterns(
            &Default::default(),
            cpmem::store::PageRequest {
                after: None,
                limit: 500,
            },
        )
        .await?
        .items
        .into_iter()
        .map(|p| p.id)
        .collect();
    let app = Application::with_store(settings, store).await?;
    let base = format!("http://127.0.0.1:{}", app.port());
    tokio::spawn(app.run_until_stopped());
    let client = reqwest::Client::new();
    let mut latencies = Vec::with_capacity(GETS);
    for i in 0..GETS + 200 {
        let url = format!("{base}/v1/cps/{}", ids[i % ids.len()]);
        let started = Instant::now();
        let response = client.get(url).bearer_auth(&secret).send().await?;
        assert_eq!(response.status(), 200);
        response.bytes().await?;
        if i >= 200 {
            latencies.push(started.elapsed()); // the first 200 warm connections and caches
        }
    }
    latencies.sort();
    println!(
        "GET /v1/cps/{{id}} ({backend}, {GETS} sequential requests): p50 {:?}  p99 {:?}  max {:?}",
        percentile(&latencies, 0.50),
        percentile(&latencies, 0.99),
        latencies[latencies.len() - 1]
    );
    Ok(())
}
