//! Service benchmarks: study import throughput, `GET /v1/cps/{id}` latency over HTTP, and
//! listing pages of 100 out of many CPs.
//!
//! `cargo bench --bench api` (release). The store is the one `CPMEM_STORE` names
//! (embedded by default; `janusgraph` with `CPMEM_JANUSGRAPH_URL`), so both are measured
//! by the same code. `CPMEM_BENCH_LISTING_CPS` sets how many CPs the listing part stores
//! first (100,000 by default; 0 skips it).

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
    let app = Application::with_store(settings.clone(), store).await?;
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

    if backend == "janusgraph" {
        gremlin_floor(&settings, &ids).await?;
    }
    let listing_cps = std::env::var("CPMEM_BENCH_LISTING_CPS")
        .ok()
        .map(|v| v.parse::<usize>())
        .transpose()?
        .unwrap_or(100_000);
    if listing_cps > 0 {
        listing(listing_cps).await?;
    }
    Ok(())
}

const PAGES: usize = 20;
const PARTICIPANTS: usize = 10;

/// Pages of 100 over HTTP out of `n` small CPs (10 participants, 4 rounds, 1% disabled):
/// the first page, the next ones by cursor, and filtered walks.
async fn listing(n: usize) -> anyhow::Result<()> {
    let dir = tempfile::tempdir()?;
    let settings = settings(dir.path());
    let store = open_store(&settings).await?;
    let backend = store.backend();
    let started = Instant::now();
    let mut disabled = Vec::new();
    for chunk in (0..n).collect::<Vec<_>>().chunks(1_000) {
        let contents = chunk
            .iter()
            .map(|&i| {
                cpmem::domain::parse_pattern_json(serde_json::json!({
                    "cp_num": i,
                    "name": format!("listing bench {i}"),
                    "participant": format!("p{}", i % PARTICIPANTS),
                    "round": 1 + i % 4,
                    "situation": [{"object": "Large rock", "location": "Top of rock pile"}],
                    "steps": [{"robot": {"action": "Wait"}}]
                }))
            })
            .collect::<Result<Vec<_>, _>>()?;
        store.import_patterns(contents, &Actor::cli()).await?;
    }
    let stored = started.elapsed();
    // 1% disabled, spread over the whole listing.
    let mut page = store
        .list_patterns(&Default::default(), cpmem::store::PageRequest::first(500))
        .await?;
    loop {
        disabled.extend(page.items.iter().step_by(100).map(|p| p.id));
        let Some(cursor) = page.next_cursor else {
            break;
        };
        page = store
            .list_patterns(
                &Default::default(),
                cpmem::store::PageRequest {
                    after: Some(cpmem::store::Cursor::decode(&cursor)?),
                    limit: 500,
                },
            )
            .await?;
    }
    for id in &disabled {
        store
            .set_status(*id, cpmem::domain::Status::Disabled, "bench", &Actor::cli())
            .await?;
    }
    println!(
        "listing ({backend}, namespace {}): {n} CPs stored in {:.1} s, {} disabled",
        settings.janusgraph.namespace,
        stored.as_secs_f64(),
        disabled.len()
    );

    let (_, secret) =
        cpmem::auth::create_key(store.as_ref(), "bench", Role::Operator, &Actor::cli()).await?;
    let app = Application::with_store(settings, store).await?;
    let base = format!("http://127.0.0.1:{}/v1/cps?limit=100", app.port());
    tokio::spawn(app.run_until_stopped());
    let client = reqwest::Client::new();
    for (what, filter) in [
        ("all", ""),
        ("status=active", "&status=active"),
        ("status=disabled", "&status=disabled"),
        ("participant=p3", "&participant=p3"),
        ("round=2", "&round=2"),
    ] {
        let mut times = Vec::with_capacity(PAGES);
        let mut cursor: Option<String> = None;
        for _ in 0..PAGES {
            let url = match &cursor {
                Some(c) => format!("{base}{filter}&cursor={c}"),
                None => format!("{base}{filter}"),
            };
            let started = Instant::now();
            let response = client.get(url).bearer_auth(&secret).send().await?;
            assert_eq!(response.status(), 200);
            let body: serde_json::Value = response.json().await?;
            times.push(started.elapsed());
            cursor = body["next_cursor"].as_str().map(str::to_owned);
            if cursor.is_none() {
                break;
            }
        }
        let first = times[0];
        times.sort();
        println!(
            "GET /v1/cps?limit=100&{what} ({backend}, {n} CPs, {} pages): first {:?}  p50 {:?}  max {:?}",
            times.len(),
            first,
            percentile(&times, 0.5),
            times[times.len() - 1]
        );
    }
    Ok(())
}

/// The same reads without HTTP, and the cheapest round trip, so the bench tells the
/// service's share of a GET from JanusGraph's.
async fn gremlin_floor(settings: &Settings, ids: &[uuid::Uuid]) -> anyhow::Result<()> {
    use cpmem::store::PatternStore;
    let store = cpmem::store::janusgraph::JanusGraphStore::open(&settings.janusgraph).await?;
    let mut pings = Vec::with_capacity(GETS);
    let mut gets = Vec::with_capacity(GETS);
    for i in 0..GETS + 200 {
        let started = Instant::now();
        store.round_trip().await?;
        let ping = started.elapsed();
        let started = Instant::now();
        store
            .get_pattern(ids[i % ids.len()])
            .await?
            .expect("an imported CP");
        if i >= 200 {
            pings.push(ping);
            gets.push(started.elapsed());
        }
    }
    for (what, mut times) in [
        ("graph.isOpen() round trip", pings),
        ("CP read, no HTTP", gets),
    ] {
        times.sort();
        println!(
            "{what} (janusgraph, {GETS} sequential): p50 {:?}  p99 {:?}",
            percentile(&times, 0.50),
            percentile(&times, 0.99)
        );
    }
    Ok(())
}
