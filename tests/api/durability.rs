//! The real binary: an acknowledged CP survives `kill -9`, and SIGTERM shuts down cleanly.

use std::net::TcpListener;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::helpers::sample_cp;

const ADMIN_KEY: &str = "cpmem_durabilitytestadminkey000000000000000000000";

struct Server {
    child: Child,
    base: String,
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

async fn start(data_dir: &Path) -> Server {
    start_with(data_dir, &[]).await
}

async fn start_with(data_dir: &Path, env: &[(&str, &str)]) -> Server {
    let port = free_port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_cpmem"))
        .args(["serve", "--bind", &format!("127.0.0.1:{port}")])
        .envs(env.iter().copied())
        .arg("--data-dir")
        .arg(data_dir)
        .env("CPMEM_ADMIN_KEY", ADMIN_KEY)
        .env("CPMEM_STORE", "embedded")
        .env("CPMEM_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("the cpmem binary starts");
    let base = format!("http://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline {
        if reqwest::get(format!("{base}/health"))
            .await
            .is_ok_and(|r| r.status() == 200)
        {
            return Server { child, base };
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!("cpmem did not answer /health within 30 s");
}

impl Drop for Server {
    // A failing assertion must not leave a server running.
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[tokio::test]
async fn an_acknowledged_cp_survives_kill_9() {
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let mut server = start(dir.path()).await;
    let created: Value = client
        .post(format!("{}/v1/cps", server.base))
        .bearer_auth(ADMIN_KEY)
        .json(&sample_cp())
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    server.child.kill().unwrap(); // SIGKILL: no chance to flush anything
    server.child.wait().unwrap();

    let server = start(dir.path()).await;
    let read: Value = client
        .get(format!(
            "{}/v1/cps/{}",
            server.base,
            created["id"].as_str().unwrap()
        ))
        .bearer_auth(ADMIN_KEY)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(read, created);
}

#[tokio::test]
async fn sigterm_stops_the_server_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let mut server = start(dir.path()).await;
    let status = Command::new("kill")
        .args(["-TERM", &server.child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        if let Some(exit) = server.child.try_wait().unwrap() {
            assert!(exit.success(), "clean exit after SIGTERM: {exit}");
            break;
        }
        assert!(
            Instant::now() < deadline,
            "still running 10 s after SIGTERM"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Waits until `check` accepts the run's JSON.
async fn poll_run(
    client: &reqwest::Client,
    server: &Server,
    id: &str,
    check: impl Fn(&Value) -> bool,
) -> Value {
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let run: Value = client
            .get(format!("{}/v1/training-runs/{id}", server.base))
            .bearer_auth(ADMIN_KEY)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if check(&run) {
            return run;
        }
        assert!(Instant::now() < deadline, "run {id} never got there: {run}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::test]
async fn a_run_killed_mid_training_is_failed_interrupted_and_the_selection_stays() {
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let model_dir = std::env::var("CPMEM_MODEL_DIR").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/models/all-MiniLM-L6-v2").to_owned()
    });
    let env = [
        ("CPMEM_TRAINING_ACTIVATION", "auto"),
        ("CPMEM_MODEL_DIR", model_dir.as_str()),
    ];
    let mut server = start_with(dir.path(), &env).await;
    let study = std::fs::read(crate::helpers::study_cps()).unwrap();
    let imported = client
        .post(format!("{}/v1/import", server.base))
        .bearer_auth(ADMIN_KEY)
        .header("content-type", "application/json")
        .body(study)
        .send()
        .await
        .unwrap();
    assert_eq!(imported.status(), 200);
    let start_run = |epochs: u32| {
        client
            .post(format!("{}/v1/training-runs", server.base))
            .bearer_auth(ADMIN_KEY)
            .json(&serde_json::json!({ "epochs": epochs }))
            .send()
    };
    let short: Value = start_run(20).await.unwrap().json().await.unwrap();
    let short_id = short["id"].as_str().unwrap().to_owned();
    poll_run(&client, &server, &short_id, |run| {
        run["status"] == "succeeded"
    })
    .await;
    let long: Value = start_run(100_000).await.unwrap().json().await.unwrap();
    let long_id = long["id"].as_str().unwrap().to_owned();
    poll_run(&client, &server, &long_id, |run| {
        run["progress"]["phase"] == "training"
    })
    .await;

    server.child.kill().unwrap();
    server.child.wait().unwrap();
    let server = start_with(dir.path(), &env).await;
    let run = poll_run(&client, &server, &long_id, |_| true).await;
    assert_eq!(run["status"], "failed");
    assert_eq!(run["reason"], "interrupted");
    let selection: Value = client
        .get(format!("{}/v1/selection", server.base))
        .bearer_auth(ADMIN_KEY)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(
        selection["active"]["run_id"],
        short_id.as_str(),
        "the earlier selection is still active"
    );
}
