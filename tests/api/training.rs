//! Training runs as background jobs, over HTTP with the real RGCN pipeline and encoder.

use std::time::{Duration, Instant};

use cpmem::domain::Role;
use reqwest::{Method, Response};
use serde_json::{Value, json};

use crate::helpers::{TestApp, error_of, spawn_app, spawn_app_with};

/// `GET /v1/training-runs/{id}`, as an operator.
async fn get_run(app: &TestApp, id: &str) -> Value {
    app.get_json(&format!("/v1/training-runs/{id}"), Role::Operator)
        .await
}

/// The `id` of an API object (a run, a CP) from its JSON.
fn id_of(object: &Value) -> &str {
    object["id"].as_str().expect("the object has an id")
}

/// What an operator does to a run: `POST /v1/training-runs/{id}/{action}`.
enum RunAction<'a> {
    Activate,
    Reject(&'a str),
    Cancel,
}

async fn act(app: &TestApp, id: &str, action: RunAction<'_>) -> Response {
    let (path, body) = match action {
        RunAction::Activate => ("activate", json!({})),
        RunAction::Reject(reason) => ("reject", json!({ "reason": reason })),
        RunAction::Cancel => ("cancel", json!({})),
    };
    app.post_json(
        &format!("/v1/training-runs/{id}/{path}"),
        Role::Operator,
        &body,
    )
    .await
}

/// Polls a run until it is finished (or `timeout` passes) and returns it.
pub async fn wait_for_run(app: &TestApp, id: &str, timeout: Duration) -> Value {
    let deadline = Instant::now() + timeout;
    loop {
        let run = get_run(app, id).await;
        if ["succeeded", "failed", "cancelled"].contains(&run["status"].as_str().unwrap()) {
            return run;
        }
        assert!(
            Instant::now() < deadline,
            "run {id} not finished within {timeout:?}: {run}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

pub async fn start_run(app: &TestApp, body: &Value) -> Value {
    let response = app
        .post_json("/v1/training-runs", Role::Operator, body)
        .await;
    assert_eq!(
        response.status(),
        202,
        "{}",
        response.text().await.unwrap_or_default()
    );
    response.json().await.unwrap()
}

/// Checks the plot is an SVG document and returns how many shapes it draws.
fn svg_shapes(text: &str) -> usize {
    let doc = roxmltree::Document::parse(text).expect("the plot is well-formed XML");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| {
            ["circle", "rect", "path", "polyline", "line", "polygon"].contains(&n.tag_name().name())
        })
        .count()
}

#[tokio::test]
async fn a_run_trains_clusters_and_its_activated_selection_is_served() {
    let app = spawn_app().await;
    app.import_study().await;
    let run = start_run(&app, &json!({"epochs": 50, "seed": 3})).await;
    assert_eq!(run["status"], "queued");
    assert_eq!(run["trigger"], "manual");
    let id = id_of(&run);

    let run = wait_for_run(&app, id, Duration::from_secs(600)).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    assert_eq!(run["cps"], 209);
    assert!(run["started_at"].is_string() && run["finished_at"].is_string());
    assert!(run["timings"]["total_seconds"].as_f64().unwrap() > 0.0);
    let result = &run["result"];
    assert_eq!(result["epochs"], 50);
    let clusters = result["clusters"].as_array().unwrap();
    assert_eq!(clusters.len(), 5);
    let sizes: u64 = clusters.iter().map(|c| c["size"].as_u64().unwrap()).sum();
    assert_eq!(sizes, 209, "every CP is in one cluster");
    let selected = run["selected_cps"].as_array().unwrap();
    assert_eq!(selected.len(), 1);
    assert_eq!(result["selected"]["cp"]["id"], selected[0]);

    for (name, url) in run["plots"].as_object().unwrap() {
        let response = app.get(url.as_str().unwrap(), Role::Operator).await;
        assert_eq!(response.status(), 200, "{name}");
        assert_eq!(response.headers()["content-type"], "image/svg+xml");
        // opened on its own, a plot may run no script and load nothing
        let csp = response.headers()["content-security-policy"]
            .to_str()
            .unwrap();
        assert!(
            csp.contains("default-src 'none'") && csp.contains("sandbox"),
            "{name}: {csp}"
        );
        let shapes = svg_shapes(&response.text().await.unwrap());
        // the t-SNE marks every CP; the curve draws at least its two series
        let least = if name == "clusters" { 209 } else { 2 };
        assert!(shapes >= least, "{name}: {shapes} shapes");
    }
    assert_eq!(run["plots"].as_object().unwrap().len(), 2);

    // approval is the default: nothing is active until an operator says so
    let selection: Value = app.get_json("/v1/selection", Role::Operator).await;
    assert_eq!(selection["active"], Value::Null);
    let response = act(&app, id, RunAction::Activate).await;
    assert_eq!(response.status(), 200);
    let selection: Value = app.get_json("/v1/selection", Role::Operator).await;
    assert_eq!(selection["active"]["run_id"], id);
    assert_eq!(selection["active"]["activated_by"], "test-operator");
    assert_eq!(selection["active"]["cps"], json!(selected));

    let episode: Value = app
        .post_json(
            "/v1/episodes",
            Role::Robot,
            &json!({"participant": "9001", "round": 1, "condition": "memory"}),
        )
        .await
        .json()
        .await
        .unwrap();
    let preload: Vec<&Value> = episode["preload"]
        .as_array()
        .unwrap()
        .iter()
        .map(|cp| &cp["id"])
        .collect();
    assert_eq!(
        preload,
        vec![&selected[0]],
        "new episodes preload the activated selection"
    );

    // neighbours come from this run's embeddings
    let similar: Value = app
        .get(
            &format!("/v1/cps/{}/similar?k=3", selected[0].as_str().unwrap()),
            Role::Operator,
        )
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(similar["run_id"], id);
    assert_eq!(similar["neighbours"].as_array().unwrap().len(), 3);
    let distances: Vec<f64> = similar["neighbours"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["distance"].as_f64().unwrap())
        .collect();
    assert!(
        distances.windows(2).all(|w| w[0] <= w[1]),
        "nearest first: {distances:?}"
    );
}

#[tokio::test]
async fn a_run_asked_for_two_trainings_trains_two_seeds() {
    let app = spawn_app().await;
    app.import_study().await;
    let run = start_run(&app, &json!({"epochs": 5, "runs": 2})).await;
    assert_eq!(run["overrides"]["runs"], 2);
    let run = wait_for_run(&app, id_of(&run), Duration::from_secs(600)).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    let seeds: Vec<&Value> = run["result"]["per_seed_picks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| &p["seed"])
        .collect();
    assert_eq!(
        seeds.len(),
        2,
        "one pick per seeded training, not the settings' five"
    );
    assert_ne!(seeds[0], seeds[1]);
    assert!(
        run["timings"]["encoder_load_seconds"].is_number(),
        "without the preload, the first run loads the encoder: {}",
        run["timings"]
    );
}

#[tokio::test]
async fn the_service_loads_its_encoder_at_start_so_no_run_loads_it() {
    let app = spawn_app_with(&[("training.preload_encoder", "true")]).await;
    app.import_study().await;
    for _ in 0..2 {
        let run = start_run(&app, &json!({"epochs": 5, "runs": 1})).await;
        let run = wait_for_run(&app, id_of(&run), Duration::from_secs(600)).await;
        assert_eq!(run["status"], "succeeded", "{run}");
        let timings = run["timings"].as_object().expect("timings");
        assert!(timings["prepare_seconds"].is_number(), "{run}");
        assert!(
            !timings.contains_key("encoder_load_seconds"),
            "the training thread loaded the encoder before this run: {run}"
        );
    }
}

#[tokio::test]
async fn a_selection_whose_cp_was_disabled_is_refused_and_a_rejected_run_stays_inactive() {
    let app = spawn_app().await;
    app.import_study().await;
    let first = start_run(&app, &json!({"epochs": 30})).await;
    let second = start_run(&app, &json!({"epochs": 30, "seed": 1})).await;
    let first = wait_for_run(&app, id_of(&first), Duration::from_secs(600)).await;
    let second = wait_for_run(&app, id_of(&second), Duration::from_secs(600)).await;
    assert_eq!(
        (first["status"].as_str(), second["status"].as_str()),
        (Some("succeeded"), Some("succeeded"))
    );

    let cp = first["selected_cps"][0].as_str().unwrap();
    let disabled = app
        .post_json(
            &format!("/v1/cps/{cp}/disable"),
            Role::Operator,
            &json!({"reason": "unsafe"}),
        )
        .await;
    assert_eq!(disabled.status(), 200);
    let refused = act(&app, id_of(&first), RunAction::Activate).await;
    let (status, code, _) = error_of(refused).await;
    assert_eq!((status, code.as_str()), (409, "conflict"));

    let second_id = id_of(&second);
    let rejected = act(&app, second_id, RunAction::Reject("pick looks odd")).await;
    assert_eq!(rejected.status(), 200);
    let rejected: Value = rejected.json().await.unwrap();
    assert_eq!(rejected["review"]["decision"], "rejected");
    assert_eq!(rejected["review"]["reason"], "pick looks odd");
    let again = act(&app, second_id, RunAction::Activate).await;
    assert_eq!(again.status(), 409);
    let selection: Value = app.get_json("/v1/selection", Role::Operator).await;
    assert_eq!(selection["active"], Value::Null);
}

#[tokio::test]
async fn a_cancelled_run_stops_long_before_its_epochs_run_out_and_activates_nothing() {
    let app = spawn_app_with(&[("training.activation", "auto")]).await;
    app.import_study().await;
    const EPOCHS: u64 = 100_000;
    let run = start_run(&app, &json!({ "epochs": EPOCHS })).await;
    let id = id_of(&run);
    // wait until it is really training
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let run = get_run(&app, id).await;
        if run["progress"]["phase"] == "training"
            && run["progress"]["epoch"].as_u64().unwrap_or(0) > 0
        {
            break;
        }
        assert!(Instant::now() < deadline, "never started training: {run}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let response = act(&app, id, RunAction::Cancel).await;
    assert_eq!(response.status(), 202);
    // The run's five trainings of 100,000 epochs take over a minute on two cores; the cancel is
    // seen at the next epoch. The wait only bounds a cancel that was not seen at all (the
    // run would end `succeeded`); how fast a cancel lands is no test's business.
    let run = wait_for_run(&app, id, Duration::from_secs(60)).await;
    assert_eq!(run["status"], "cancelled", "{run}");
    let epoch = run["progress"]["epoch"].as_u64();
    assert!(
        epoch.is_some_and(|e| e < EPOCHS),
        "the cancelled run says it trained to epoch {epoch:?}: {run}"
    );
    let selection: Value = app.get_json("/v1/selection", Role::Operator).await;
    assert_eq!(
        selection["active"],
        Value::Null,
        "a cancelled run activates nothing, even with auto activation"
    );
    let again = act(&app, id, RunAction::Cancel).await;
    assert_eq!(again.status(), 409);
}

#[tokio::test]
async fn a_queued_run_can_be_cancelled_and_busy_requests_can_be_refused() {
    let app = spawn_app_with(&[("training.when_busy", "reject")]).await;
    app.import_study().await;
    let running = start_run(&app, &json!({"epochs": 100000})).await;
    let (status, code, _) = error_of(
        app.post_json("/v1/training-runs", Role::Operator, &json!({"epochs": 10}))
            .await,
    )
    .await;
    assert_eq!((status, code.as_str()), (409, "conflict"));
    let cancel = act(&app, id_of(&running), RunAction::Cancel).await;
    assert_eq!(cancel.status(), 202);
    wait_for_run(&app, id_of(&running), Duration::from_secs(60)).await;

    let app = spawn_app().await;
    app.import_study().await;
    let first = start_run(&app, &json!({"epochs": 100000})).await;
    let queued = start_run(&app, &json!({"epochs": 10})).await;
    let listed: Value = app.get_json("/v1/training-runs", Role::Operator).await;
    assert_eq!(listed["items"][0]["id"], queued["id"], "newest first");
    let response = act(&app, id_of(&queued), RunAction::Cancel).await;
    let cancelled: Value = response.json().await.unwrap();
    assert_eq!(
        cancelled["status"], "cancelled",
        "a queued run is cancelled at once"
    );
    // A `null` body is the optional body's "no overrides".
    let with_defaults = start_run(&app, &Value::Null).await;
    assert_eq!(with_defaults["status"], "queued", "{with_defaults}");
    let overrides = with_defaults["overrides"].as_object().expect("overrides");
    assert!(
        overrides.values().all(Value::is_null),
        "null asks for no overrides: {with_defaults}"
    );
    act(&app, id_of(&with_defaults), RunAction::Cancel).await;
    act(&app, id_of(&first), RunAction::Cancel).await;
}

#[tokio::test]
async fn a_run_with_an_encoder_whose_model_is_missing_is_a_503_naming_its_fetch_command() {
    let tmp = tempfile::tempdir().unwrap();
    let minilm = tmp.path().join("all-MiniLM-L6-v2");
    let app = spawn_app_with(&[("model_dir", minilm.to_str().unwrap())]).await;
    for (encoder, command) in [
        ("mpnet", "`cpmem model fetch --model mpnet`"),
        ("minilm", "`cpmem model fetch`"),
    ] {
        let response = app
            .post_json(
                "/v1/training-runs",
                Role::Operator,
                &json!({"encoder": encoder}),
            )
            .await;
        let status = response.status();
        let body: Value = response.json().await.unwrap();
        let message = body["error"]["message"].as_str().unwrap_or_default();
        assert_eq!(status, 503, "{encoder}: {body}");
        assert!(message.contains(command), "{encoder}: {message}");
    }
}

#[tokio::test]
async fn bad_run_requests_are_refused() {
    let app = spawn_app().await;
    for (body, field) in [
        (json!({"epochs": 0}), "epochs"),
        (json!({"k": 1}), "k"),
        (json!({"runs": 0}), "runs"),
        (json!({"runs": 21}), "runs"),
        (json!({"runs": -1}), "runs"),
        (json!({"lr": 0.1}), "lr"),
        (json!({"epochs": "many"}), "epochs"),
        (json!({"encoder": "bert"}), "encoder"),
    ] {
        let (status, _, named) = error_of(
            app.post_json("/v1/training-runs", Role::Operator, &body)
                .await,
        )
        .await;
        assert_eq!((status, named.as_deref()), (422, Some(field)), "{body}");
    }
    let (status, _, _) = error_of(
        app.get(
            &format!("/v1/training-runs/{}", uuid::Uuid::new_v4()),
            Role::Operator,
        )
        .await,
    )
    .await;
    assert_eq!(status, 404);
    let (status, _, _) = error_of(
        app.get(
            &format!(
                "/v1/training-runs/{}/plots/secret.txt",
                uuid::Uuid::new_v4()
            ),
            Role::Operator,
        )
        .await,
    )
    .await;
    assert_eq!(status, 404);
    let (status, _, _) = error_of(
        app.get(
            &format!("/v1/cps/{}/similar", uuid::Uuid::new_v4()),
            Role::Operator,
        )
        .await,
    )
    .await;
    assert_eq!(status, 404, "no run yet");
    let listed: Value = app.get_json("/v1/training-runs", Role::Operator).await;
    assert_eq!(listed["items"], json!([]), "nothing was filed");
    let response = app
        .request(Method::POST, "/v1/training-runs", Some(Role::Robot))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 403);
}

/// The store's change counter now.
async fn latest_change(app: &TestApp) -> u64 {
    app.store
        .changes_since(i64::MAX as u64)
        .await
        .expect("the change counter reads")
        .latest
}

async fn runs(app: &TestApp) -> Vec<Value> {
    let listed: Value = app.get_json("/v1/training-runs", Role::Operator).await;
    listed["items"].as_array().unwrap().clone()
}

#[tokio::test]
async fn the_schedule_runs_only_when_enough_cps_changed() {
    let app = spawn_app_with(&[
        ("training.schedule.interval_secs", "1"),
        ("training.schedule.min_new_cps", "3"),
        ("training.activation", "auto"),
    ])
    .await;
    tokio::time::sleep(Duration::from_millis(2500)).await;
    assert!(runs(&app).await.is_empty(), "no CPs, no run");

    app.import_study().await;
    let deadline = Instant::now() + Duration::from_secs(600);
    let first = loop {
        if let Some(run) = runs(&app).await.first().cloned() {
            break run;
        }
        assert!(Instant::now() < deadline, "the schedule never filed a run");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(first["trigger"], "schedule");
    // A run may read its CPs while the import is still going (a slow store, or a run on a
    // few CPs that ends before the import does); the CPs imported after it rightly file
    // another run, as often as min_new_cps more have changed. That settles once the newest
    // run has read all but fewer than min_new_cps of the changes.
    let min_new_cps = 3;
    let (settled, unread) = loop {
        let now = runs(&app).await;
        let newest = wait_for_run(&app, id_of(&now[0]), Duration::from_secs(900)).await;
        assert_eq!(newest["status"], "succeeded", "{newest}");
        let unread = latest_change(&app).await - newest["change_seq"].as_u64().unwrap();
        if unread < min_new_cps {
            break (now, unread);
        }
        let deadline = Instant::now() + Duration::from_secs(60);
        while runs(&app).await.len() == now.len() {
            assert!(
                Instant::now() < deadline,
                "{unread} CPs changed after the newest run read its CPs, and no run followed"
            );
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    };
    // Each run came only after at least min_new_cps changes past the one before it.
    let mut read_at = Vec::new();
    for run in settled.iter().rev() {
        read_at.push(
            get_run(&app, id_of(run)).await["change_seq"]
                .as_u64()
                .unwrap(),
        );
    }
    for pair in read_at.windows(2) {
        assert!(
            pair[1] >= pair[0] + min_new_cps,
            "a run came after fewer than {min_new_cps} changes: {read_at:?}"
        );
    }
    let filed = settled.len();

    // nothing changed since: several ticks pass without a run
    tokio::time::sleep(Duration::from_millis(3500)).await;
    assert_eq!(runs(&app).await.len(), filed, "no change, no run");

    // changes below min_new_cps = 3, counting those the newest run did not read ...
    let listed: Value = app.get_json("/v1/cps?limit=3", Role::Operator).await;
    let ids: Vec<&str> = listed["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(id_of)
        .collect();
    let below = (min_new_cps - 1 - unread) as usize;
    for id in &ids[..below] {
        app.post_json(
            &format!("/v1/cps/{id}/disable"),
            Role::Operator,
            &json!({"reason": "schedule test"}),
        )
        .await;
    }
    tokio::time::sleep(Duration::from_millis(3500)).await;
    assert_eq!(
        runs(&app).await.len(),
        filed,
        "{} changes are not enough",
        min_new_cps - 1
    );
    // ... and one more is
    app.post_json(
        &format!("/v1/cps/{}/disable", ids[below]),
        Role::Operator,
        &json!({"reason": "schedule test"}),
    )
    .await;
    let deadline = Instant::now() + Duration::from_secs(60);
    while runs(&app).await.len() < filed + 1 {
        assert!(
            Instant::now() < deadline,
            "{min_new_cps} changes did not trigger a run"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let newest = runs(&app).await[0].clone();
    assert_eq!(newest["trigger"], "schedule");
    wait_for_run(&app, id_of(&newest), Duration::from_secs(900)).await;
}

#[tokio::test]
async fn without_the_model_the_service_runs_and_training_answers_503_naming_the_fix() {
    let missing = tempfile::tempdir().unwrap();
    let model_dir = missing.path().join("no-model");
    let app = spawn_app_with(&[("model_dir", model_dir.to_str().unwrap())]).await;
    let health = app
        .request(Method::GET, "/health", None)
        .send()
        .await
        .unwrap();
    assert_eq!(health.status(), 200, "the service starts without the model");
    let response = app
        .post_json("/v1/training-runs", Role::Operator, &json!({}))
        .await;
    assert_eq!(response.status(), 503);
    let body: Value = response.json().await.unwrap();
    assert_eq!(body["error"]["code"], "unavailable");
    assert!(
        body["error"]["message"]
            .as_str()
            .unwrap()
            .contains("cpmem model fetch"),
        "{body}"
    );
    assert_eq!(runs(&app).await.len(), 0, "nothing was queued");
}

/// Polls the run list until `found` picks a run out of it (or 60 s pass).
async fn wait_for_listed(app: &TestApp, what: &str, found: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        if let Some(run) = runs(app).await.into_iter().find(&found) {
            return run;
        }
        assert!(Instant::now() < deadline, "no {what} within 60 s");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test]
async fn cpmem_train_records_its_run_and_trains_only_when_no_service_run_does() {
    let app = spawn_app().await;
    app.import_study().await;
    let served = start_run(&app, &json!({"epochs": 300, "runs": 1})).await;
    let served_id = id_of(&served).to_owned();
    wait_for_listed(&app, "running service run", |r| {
        r["id"] == served_id.as_str() && r["status"] == "running"
    })
    .await;

    let cli = app
        .cli()
        .args([
            "train", "--epochs", "200", "--runs", "1", "--seed", "11", "--json",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("cpmem train starts");
    // The CLI waits for the service's run; a run the service files meanwhile waits for it.
    let recorded = wait_for_listed(&app, "cli run", |r| r["trigger"] == "cli").await;
    let cli_id = id_of(&recorded).to_owned();
    let queued_behind = start_run(&app, &json!({"epochs": 20, "runs": 1})).await;

    let cli = tokio::task::spawn_blocking(move || cli.wait_with_output())
        .await
        .unwrap()
        .unwrap();
    let stderr = String::from_utf8_lossy(&cli.stderr);
    assert!(cli.status.success(), "{stderr}");
    assert!(stderr.contains("waiting for"), "{stderr}");
    let printed: Value = serde_json::from_slice(&cli.stdout).expect("the run's JSON document");

    let served = wait_for_run(&app, &served_id, Duration::from_secs(120)).await;
    assert_eq!(served["status"], "succeeded", "{served}");
    let recorded = wait_for_run(&app, &cli_id, Duration::from_secs(5)).await;
    assert_eq!(recorded["status"], "succeeded", "{recorded}");
    assert_eq!(recorded["requested_by"], "cli");
    assert_eq!(recorded["overrides"]["epochs"], 200);
    assert_eq!(recorded["overrides"]["seed"], 11);
    assert_eq!(
        recorded["result"], printed,
        "the API shows what the CLI printed"
    );
    assert_eq!(recorded["progress"]["phase"], "done");
    // One trainer at a time: the CLI trained after the service's run, before the next one.
    let (served_end, cli_start, cli_end) = (
        served["finished_at"].as_str().unwrap(),
        recorded["started_at"].as_str().unwrap(),
        recorded["finished_at"].as_str().unwrap(),
    );
    let at = |t: &str| chrono::DateTime::parse_from_rfc3339(t).unwrap();
    assert!(
        at(served_end) <= at(cli_start),
        "{served_end} / {cli_start}"
    );
    let behind = wait_for_run(&app, id_of(&queued_behind), Duration::from_secs(120)).await;
    assert_eq!(behind["status"], "succeeded", "{behind}");
    assert!(at(cli_end) <= at(behind["started_at"].as_str().unwrap()));
    // Its plots are served like a service run's.
    let plots = recorded["plots"].as_object().unwrap();
    assert_eq!(plots.len(), 2, "{recorded}");
    for url in plots.values() {
        let plot = app.get(url.as_str().unwrap(), Role::Operator).await;
        assert_eq!(plot.status(), 200, "{url}");
        assert!(svg_shapes(&plot.text().await.unwrap()) > 0);
    }
}
