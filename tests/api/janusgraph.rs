//! The service on JanusGraph next to the embedded store, and through a JanusGraph outage.
//! These start apps on both stores whatever `CPMEM_STORE` says; without a JanusGraph
//! server they are skipped loudly (and fail under `CI=true`).

use std::time::Duration;

use cpmem::domain::Role;
use reqwest::Method;
use serde_json::Value;

use crate::helpers::{TestApp, error_of, sample_cp, spawn_app_with};

fn janusgraph_url() -> String {
    std::env::var("CPMEM_JANUSGRAPH_URL").unwrap_or_else(|_| "ws://127.0.0.1:8182/gremlin".into())
}

/// The server's `host:port`, from its `ws://host:port/gremlin` URL.
fn janusgraph_address() -> String {
    janusgraph_url()
        .trim_start_matches("ws://")
        .split('/')
        .next()
        .unwrap()
        .to_owned()
}

/// Whether a JanusGraph server answers; panics instead under `CI=true`.
async fn janusgraph_answers() -> bool {
    let url = janusgraph_url();
    let answer = async {
        let gremlin = cpmem::store::janusgraph::Gremlin::connect(&url, 1).await?;
        gremlin
            .run_plain("graph.isOpen()", Duration::from_secs(5))
            .await
    }
    .await;
    match answer {
        Ok(_) => true,
        Err(why) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("CI=true and JanusGraph at {url} is unavailable: {why}")
        }
        Err(why) => {
            eprintln!(
                "\n!!!!!!!! SKIPPED: no JanusGraph at {url} ({why}).\n\
                 !!!!!!!! Start one with scripts/janusgraph.sh start (CI=true makes this a failure).\n"
            );
            false
        }
    }
}

async fn spawn_on(store: &str) -> TestApp {
    let url = janusgraph_url();
    spawn_app_with(&[("store", store), ("janusgraph.url", &url)]).await
}

/// The parts of a CP's JSON that do not depend on where or when it was stored.
fn portable(mut cp: Value) -> Value {
    let object = cp.as_object_mut().expect("a CP is an object");
    for key in ["id", "created_at", "updated_at"] {
        assert!(object.remove(key).is_some(), "{key} missing");
    }
    cp
}

async fn all_cps(app: &TestApp) -> Vec<Value> {
    let response = app.get("/v1/cps?limit=500", Role::Operator).await;
    assert_eq!(response.status(), 200);
    let body: Value = response.json().await.unwrap();
    assert!(body["next_cursor"].is_null(), "more than one page");
    body["items"].as_array().unwrap().clone()
}

#[tokio::test]
async fn a_janusgraph_cp_and_an_embedded_cp_read_back_identically() {
    if !janusgraph_answers().await {
        return;
    }
    let embedded = spawn_on("embedded").await;
    let graph = spawn_on("janusgraph").await;
    assert_eq!(graph.store.backend(), "janusgraph");
    assert_eq!(embedded.store.backend(), "embedded");

    // One CP through the API on both.
    let mut read = Vec::new();
    for app in [&embedded, &graph] {
        let created = app.create_cp(&sample_cp()).await;
        let id = created["id"].as_str().unwrap();
        let response = app.get(&format!("/v1/cps/{id}"), Role::Operator).await;
        assert_eq!(response.status(), 200);
        let body: Value = response.json().await.unwrap();
        assert_eq!(body, created);
        read.push(portable(body));
    }
    assert_eq!(read[0], read[1]);

    // The whole study on both: every CP reads back the same, by cp_num.
    for app in [&embedded, &graph] {
        let summary = app.import_study().await;
        assert_eq!(summary["created"], 209, "{summary}");
    }
    let by_num = |cps: Vec<Value>| {
        let mut cps: Vec<Value> = cps
            .into_iter()
            .filter(|cp| !cp["cp_num"].is_null())
            .map(portable)
            .collect();
        cps.sort_by_key(|cp| cp["cp_num"].as_u64());
        cps
    };
    let from_embedded = by_num(all_cps(&embedded).await);
    let from_graph = by_num(all_cps(&graph).await);
    assert_eq!(from_embedded.len(), 209);
    assert_eq!(from_embedded, from_graph);
}

async fn ready(app: &TestApp) -> (u16, Value) {
    let response = app
        .request(Method::GET, "/ready", None)
        .send()
        .await
        .unwrap();
    let status = response.status().as_u16();
    (status, response.json().await.unwrap())
}

fn janusgraph_script(command: &str) {
    let status = std::process::Command::new("scripts/janusgraph.sh")
        .arg(command)
        .status()
        .expect("scripts/janusgraph.sh runs");
    assert!(status.success(), "scripts/janusgraph.sh {command} failed");
}

async fn run_script(command: &'static str) {
    tokio::task::spawn_blocking(move || janusgraph_script(command))
        .await
        .expect("the script ran");
}

/// Whether the tests that restart the shared server may run: only with
/// `CPMEM_JANUSGRAPH_OUTAGE_TEST=1` and a server that answers.
async fn may_restart_the_server(test: &str) -> bool {
    if !std::env::var("CPMEM_JANUSGRAPH_OUTAGE_TEST").is_ok_and(|v| v == "1") {
        eprintln!(
            "{test} test not run: set CPMEM_JANUSGRAPH_OUTAGE_TEST=1 (it restarts the server)"
        );
        return false;
    }
    janusgraph_answers().await
}

/// Restarts the server if the test holding it fails, so a failure that stopped or broke the
/// server does not fail the tests after it too.
struct RestartIfFailed;

impl Drop for RestartIfFailed {
    fn drop(&mut self) {
        if std::thread::panicking() {
            for command in ["stop", "start"] {
                // Not `janusgraph_script`: a panic while unwinding would abort the run.
                let status = std::process::Command::new("scripts/janusgraph.sh")
                    .arg(command)
                    .status();
                eprintln!("after the failure: scripts/janusgraph.sh {command}: {status:?}");
            }
        }
    }
}

/// Whether `/ready` says 200 again within 30 s of a restart, without restarting the service.
async fn ready_again(app: &TestApp) -> bool {
    for _ in 0..60 {
        if ready(app).await.0 == 200 {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    false
}

/// Ticks as a robot sends them, every 50 ms until `stop`; the statuses, in order.
fn tick_until(
    app: &TestApp,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> tokio::task::JoinHandle<Vec<u16>> {
    let request = app
        .request(Method::POST, "/v1/match", Some(Role::Robot))
        .json(&serde_json::json!({"facts": [{"object": "Large rock", "location": "Top of rock pile"}]}));
    tokio::spawn(async move {
        let mut statuses = Vec::new();
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let request = request.try_clone().expect("a JSON request clones");
            statuses.push(request.send().await.map_or(0, |r| r.status().as_u16()));
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        statuses
    })
}

/// Writes CPs back to back until `stop`; each answer as (status, code, Retry-After).
/// `created` counts the 201s as they come.
fn write_until(
    app: &TestApp,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    created: std::sync::Arc<std::sync::atomic::AtomicUsize>,
) -> tokio::task::JoinHandle<Vec<(u16, String, Option<String>)>> {
    let request = app
        .request(Method::POST, "/v1/cps", Some(Role::Robot))
        .json(&sample_cp());
    tokio::spawn(async move {
        let mut answers = Vec::new();
        while !stop.load(std::sync::atomic::Ordering::Relaxed) {
            let request = request.try_clone().expect("a JSON request clones");
            let Ok(response) = request.send().await else {
                answers.push((0, "no answer".into(), None));
                continue;
            };
            let status = response.status().as_u16();
            let retry_after = response
                .headers()
                .get("retry-after")
                .map(|v| v.to_str().unwrap_or_default().to_owned());
            let body: Value = response.json().await.unwrap_or_default();
            let code = body["error"]["code"]
                .as_str()
                .unwrap_or_default()
                .to_owned();
            answers.push((status, code, retry_after));
            if status == 201 {
                created.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            } else {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        }
        answers
    })
}

/// Stops and restarts the shared server, so only with `CPMEM_JANUSGRAPH_OUTAGE_TEST=1`
/// (and a server that scripts/janusgraph.sh manages). Ticks go on answering 200 all
/// through (their keys were verified before), and writes during the shutdown get 503s
/// that say whether they may have been applied, never a 500.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_janusgraph_outage_is_a_503_and_the_service_recovers_by_itself() {
    if !may_restart_the_server("outage").await {
        return;
    }
    let _restart = RestartIfFailed;
    let app = spawn_on("janusgraph").await;
    let before = app.create_cp(&sample_cp()).await;
    let id = before["id"].as_str().unwrap().to_owned();
    assert_eq!(ready(&app).await.0, 200);

    let stop_ticks = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let ticks = tick_until(&app, stop_ticks.clone());
    let stop_writes = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let created = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let writes = write_until(&app, stop_writes.clone(), created.clone());
    // Stop the server while writes are flowing: wait for the first ones (a loaded machine
    // can take longer than any fixed pause), then give them a moment more.
    for _ in 0..600 {
        if created.load(std::sync::atomic::Ordering::Relaxed) >= 3 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    run_script("stop").await;
    stop_writes.store(true, std::sync::atomic::Ordering::Relaxed);
    let writes = writes.await.unwrap();
    assert!(
        writes.iter().any(|w| w.0 == 201),
        "no write before the stop: {writes:?}"
    );
    for (status, code, retry_after) in &writes {
        match status {
            201 => {}
            503 => {
                assert!(
                    code == "unavailable" || code == "outcome_unknown",
                    "503 with code {code}"
                );
                assert_eq!(retry_after.as_deref(), Some("5"));
            }
            other => panic!("a write during the shutdown got {other} ({code}): {writes:?}"),
        }
    }

    let (status, body) = ready(&app).await;
    assert_eq!(status, 503, "{body}");
    assert_eq!(body["status"], "unavailable");
    assert_eq!(body["store"], "janusgraph");
    let response = app.post_json("/v1/cps", Role::Robot, &sample_cp()).await;
    assert_eq!(response.headers()["retry-after"], "5");
    let (status, code, _) = error_of(response).await;
    assert_eq!((status, code.as_str()), (503, "unavailable"));

    run_script("start").await;
    // No restart of the service: its pool reconnects on its own.
    assert!(
        ready_again(&app).await,
        "/ready stayed 503 after JanusGraph came back"
    );
    stop_ticks.store(true, std::sync::atomic::Ordering::Relaxed);
    let ticks = ticks.await.unwrap();
    let failed: Vec<_> = ticks.iter().filter(|s| **s != 200).collect();
    assert!(
        failed.is_empty(),
        "{} of {} ticks during the outage did not answer 200: {failed:?}",
        failed.len(),
        ticks.len()
    );
    // What was acknowledged before the outage is still there, and writes work again.
    let response = app.get(&format!("/v1/cps/{id}"), Role::Operator).await;
    assert_eq!(response.status(), 200);
    assert_eq!(response.json::<Value>().await.unwrap(), before);
    let after = app.create_cp(&sample_cp()).await;
    assert_ne!(after["id"], before["id"]);
}

/// Runs `script` on the JanusGraph server itself, over its HTTP endpoint (as an operator's
/// console would, not through cpmem): its status and its answer's message.
async fn on_the_server(script: &str) -> (u16, String) {
    let address = janusgraph_address();
    let response = reqwest::Client::new()
        .post(format!("http://{address}/"))
        .timeout(Duration::from_secs(90))
        .json(&serde_json::json!({ "gremlin": script }))
        .send()
        .await
        .expect("JanusGraph's HTTP endpoint answers");
    let status = response.status().as_u16();
    let body: Value = response.json().await.unwrap_or_default();
    (
        status,
        body["message"].as_str().unwrap_or_default().to_owned(),
    )
}

/// A read of the storage, sent straight to the server.
const STORAGE_READ: &str =
    "g.V().has('schema_migration', 'migration_scope', 'schema').count().next()";

/// Breaks the shared server's storage, so only with `CPMEM_JANUSGRAPH_OUTAGE_TEST=1`, and
/// restarts the server after. An interrupt in BerkeleyJE's I/O invalidates its environment:
/// every later read fails while `graph.isOpen()` still says true. The server's time limit
/// stops a script that way (a 40 s read loop ended like this by hand, twice); here the script
/// interrupts itself before its commit, which does the same at once. `/ready` must say 503
/// then, so a load balancer or an operator sees what the robots would meet.
#[tokio::test]
async fn a_janusgraph_that_can_no_longer_read_is_not_ready() {
    if !may_restart_the_server("broken-storage").await {
        return;
    }
    let _restart = RestartIfFailed;
    let app = spawn_on("janusgraph").await;
    assert_eq!(ready(&app).await.0, 200);
    assert_eq!(on_the_server(STORAGE_READ).await.0, 200);

    let audit_id = uuid::Uuid::new_v4();
    let (status, message) = on_the_server(&format!(
        "graph.addVertex(T.label, 'audit', 'ns', 'broken-storage-test', 'audit_id', '{audit_id}'); \
         Thread.currentThread().interrupt(); graph.tx().commit(); 1"
    ))
    .await;
    assert_eq!(status, 500, "the interrupted commit: {message}");
    let (read, why) = on_the_server(STORAGE_READ).await;
    assert_eq!(read, 500, "the storage still reads after the interrupt");
    assert_eq!(
        on_the_server("graph.isOpen()").await.0,
        200,
        "the graph says it is open"
    );

    let (status, body) = ready(&app).await;
    assert_eq!(
        status, 503,
        "every read fails ({why}) but /ready said {body}"
    );
    assert_eq!(body["status"], "unavailable");
    let (status, code, _) =
        error_of(app.post_json("/v1/cps", Role::Robot, &sample_cp()).await).await;
    assert_eq!(
        (status, code.as_str()),
        (503, "unavailable"),
        "a write meanwhile"
    );

    run_script("stop").await;
    run_script("start").await;
    assert!(
        ready_again(&app).await,
        "/ready stayed 503 after the restart"
    );
    app.create_cp(&sample_cp()).await;
}

/// Forwards a local port to the JanusGraph server until the returned handle is dropped
/// (or aborted), which cuts every connection: an outage of this app's store alone,
/// without stopping the server other tests share.
async fn proxy_to_janusgraph() -> (String, tokio::task::JoinHandle<()>) {
    let target = janusgraph_address();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("ws://{}/gremlin", listener.local_addr().unwrap());
    let handle = tokio::spawn(async move {
        let mut pipes = tokio::task::JoinSet::new();
        while let Ok((mut client, _)) = listener.accept().await {
            let target = target.clone();
            pipes.spawn(async move {
                if let Ok(mut server) = tokio::net::TcpStream::connect(&target).await {
                    let _ = tokio::io::copy_bidirectional(&mut client, &mut server).await;
                }
            });
        }
    });
    (url, handle)
}

#[tokio::test]
async fn ready_tells_anonymous_callers_only_that_the_store_is_unreachable() {
    if !janusgraph_answers().await {
        return;
    }
    let (url, proxy) = proxy_to_janusgraph().await;
    let app = spawn_app_with(&[("store", "janusgraph"), ("janusgraph.url", &url)]).await;
    assert_eq!(ready(&app).await.0, 200);
    // The operator's key is verified while the store answers.
    assert_eq!(app.get("/v1/cps", Role::Operator).await.status(), 200);

    proxy.abort();
    let _ = proxy.await;
    let (status, body) = ready(&app).await;
    assert_eq!(status, 503, "{body}");
    assert_eq!(body["reason"], "unreachable", "{body}");
    let response = app.get("/ready", Role::Operator).await;
    assert_eq!(response.status(), 503);
    let body: Value = response.json().await.unwrap();
    let reason = body["reason"].as_str().unwrap();
    assert_ne!(reason, "unreachable", "an operator reads the cause: {body}");
}
