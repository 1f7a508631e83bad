//! `spawn_app()`: the service on a random port with a fresh store and one key per role.

use std::sync::Arc;

use cpmem::config::Settings;
use cpmem::domain::{Actor, Role};
use cpmem::startup::{Application, open_store};
use reqwest::{Method, RequestBuilder, Response};
use serde_json::Value;

/// A file of the co-learning study data (`CPMEM_STUDY_DATA`, default
/// `../shared/data/co-learning`). The folder is checked once: without it every test that
/// needs it fails at once, with the same one-line reason naming the setting.
pub fn study_file(file: &'static str) -> std::path::PathBuf {
    static DIR: std::sync::OnceLock<Result<std::path::PathBuf, String>> =
        std::sync::OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let dir = cpmem::config::study_data_dir();
        for needed in [cpmem::config::STUDY_CPS, cpmem::config::STUDY_ROUNDS] {
            cpmem::config::study_file(&dir, needed).map_err(|e| e.to_string())?;
        }
        Ok(dir)
    });
    match dir {
        Ok(dir) => dir.join(file),
        Err(why) => panic!("{why}"),
    }
}

/// The study's CP export.
pub fn study_cps() -> std::path::PathBuf {
    study_file(cpmem::config::STUDY_CPS)
}

pub struct Keys {
    pub robot: String,
    pub operator: String,
    pub admin: String,
}

impl Keys {
    pub fn for_role(&self, role: Role) -> &str {
        match role {
            Role::Robot => &self.robot,
            Role::Operator => &self.operator,
            Role::Admin => &self.admin,
        }
    }
}

pub struct TestApp {
    pub base: String,
    pub client: reqwest::Client,
    pub keys: Keys,
    pub store: Arc<dyn cpmem::store::Store>,
    /// What the service started with, so a `cpmem` command can use the same store.
    pub settings: Settings,
    _dir: tempfile::TempDir,
}

/// Settings for a test instance: the store named by `CPMEM_STORE` (embedded by default).
/// [`test_settings`] with extra settings, e.g. `("training.activation", "auto")`.
pub fn test_settings_with(data_dir: &std::path::Path, extra: &[(&str, &str)]) -> Settings {
    let mut env: Vec<(&str, String)> = vec![
        ("bind", "127.0.0.1:0".into()),
        ("data_dir", data_dir.display().to_string()),
        (
            "log",
            std::env::var("TEST_LOG").unwrap_or_else(|_| "off".into()),
        ),
        // Each test app has a trainer of its own; loading the encoder in every one of them,
        // run or no run, would cost the suite a model's load and memory per test. The test
        // of the preload asks for it.
        ("training.preload_encoder", "false".into()),
    ];
    for (var, key) in [
        ("CPMEM_STORE", "store"),
        ("CPMEM_JANUSGRAPH_URL", "janusgraph.url"),
    ] {
        if let Ok(value) = std::env::var(var) {
            env.push((key, value));
        }
    }
    // On JanusGraph each test app gets a namespace of its own: a fresh store, as on disk.
    let namespace = format!("test-{}", uuid::Uuid::new_v4().simple());
    env.push(("janusgraph.namespace", namespace));
    let extra: Vec<(&str, String)> = extra.iter().map(|(k, v)| (*k, (*v).to_owned())).collect();
    Settings::from_layers(None, &env, &extra).expect("test settings are valid")
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(&[]).await
}

/// The service with extra settings (see [`test_settings_with`]).
pub async fn spawn_app_with(extra: &[(&str, &str)]) -> TestApp {
    let dir = tempfile::tempdir().expect("temp dir");
    let settings = test_settings_with(dir.path(), extra);
    if std::env::var_os("TEST_LOG").is_some() {
        cpmem::telemetry::init(&settings.log, settings.log_format);
    }
    let store = open_store(&settings).await.expect("store opens");
    let app = Application::with_store(settings.clone(), store.clone())
        .await
        .expect("app builds");
    let port = app.port();
    let mut keys = Vec::new();
    for role in [Role::Robot, Role::Operator, Role::Admin] {
        let (_, secret) =
            cpmem::auth::create_key(store.as_ref(), &format!("test-{role}"), role, &Actor::cli())
                .await
                .expect("key created");
        keys.push(secret);
    }
    tokio::spawn(app.run_until_stopped());
    let [robot, operator, admin]: [String; 3] = keys.try_into().expect("three keys");
    TestApp {
        base: format!("http://127.0.0.1:{port}"),
        client: reqwest::Client::new(),
        keys: Keys {
            robot,
            operator,
            admin,
        },
        store,
        settings,
        _dir: dir,
    }
}

/// Another replica of `of`'s service: the same store, its own caches and port, the same
/// keys. Fails as the service's start would (e.g. on a bad `admin_key` in `extra`).
pub async fn spawn_replica(of: &TestApp, extra: &[(&str, &str)]) -> anyhow::Result<TestApp> {
    let dir = tempfile::tempdir().expect("temp dir");
    let settings = test_settings_with(dir.path(), extra);
    let app = Application::with_store(settings.clone(), of.store.clone()).await?;
    let port = app.port();
    tokio::spawn(app.run_until_stopped());
    Ok(TestApp {
        base: format!("http://127.0.0.1:{port}"),
        client: reqwest::Client::new(),
        keys: Keys {
            robot: of.keys.robot.clone(),
            operator: of.keys.operator.clone(),
            admin: of.keys.admin.clone(),
        },
        store: of.store.clone(),
        settings,
        _dir: dir,
    })
}

impl TestApp {
    /// The `cpmem` binary on this service's store (its data directory, or its JanusGraph
    /// namespace).
    pub fn cli(&self) -> std::process::Command {
        let store = match self.settings.store {
            cpmem::config::StoreKind::Embedded => "embedded",
            cpmem::config::StoreKind::Janusgraph => "janusgraph",
        };
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_cpmem"));
        command
            .env("CPMEM_STORE", store)
            .env("CPMEM_DATA_DIR", &self.settings.data_dir)
            .env("CPMEM_JANUSGRAPH_URL", &self.settings.janusgraph.url)
            .env(
                "CPMEM_JANUSGRAPH_NAMESPACE",
                &self.settings.janusgraph.namespace,
            )
            .env("CPMEM_LOG", "warn");
        command
    }

    pub fn request(&self, method: Method, path: &str, role: Option<Role>) -> RequestBuilder {
        let builder = self.client.request(method, format!("{}{path}", self.base));
        match role {
            Some(role) => builder.bearer_auth(self.keys.for_role(role)),
            None => builder,
        }
    }

    pub async fn post_json(&self, path: &str, role: Role, body: &Value) -> Response {
        self.request(Method::POST, path, Some(role))
            .json(body)
            .send()
            .await
            .expect("request sent")
    }

    pub async fn get(&self, path: &str, role: Role) -> Response {
        self.request(Method::GET, path, Some(role))
            .send()
            .await
            .expect("request sent")
    }

    /// GET and parse the JSON body, whatever the status (callers that care check it).
    pub async fn get_json<T: serde::de::DeserializeOwned>(&self, path: &str, role: Role) -> T {
        self.get(path, role).await.json().await.expect("JSON body")
    }

    /// Stores a CP and returns its JSON.
    pub async fn create_cp(&self, body: &Value) -> Value {
        let response = self.post_json("/v1/cps", Role::Robot, body).await;
        assert_eq!(
            response.status(),
            201,
            "create failed: {}",
            response.text().await.unwrap_or_default()
        );
        response.json().await.expect("CP JSON")
    }

    pub async fn import_study(&self) -> Value {
        let body = std::fs::read(study_cps()).expect("the study's CP export reads");
        let response = self
            .request(Method::POST, "/v1/import", Some(Role::Admin))
            .header("content-type", "application/json")
            .body(body)
            .send()
            .await
            .expect("request sent");
        assert_eq!(response.status(), 200);
        response.json().await.expect("summary JSON")
    }

    pub async fn cp_count(&self) -> u64 {
        self.store
            .count_patterns(&Default::default())
            .await
            .expect("count")
    }
}

/// A small valid CP in the service's model.
pub fn sample_cp() -> Value {
    serde_json::json!({
        "name": "Clear the top",
        "participant": "4081",
        "round": 3,
        "situation": [{"object": "Large rock", "location": "Top of rock pile"}],
        "steps": [
            {"human": null, "robot": {"action": "Pick up <object> in <location>", "object": "Large rock", "location": "Top of rock pile"}},
            {"robot": {"action": "Drop <object> in <location>", "object": "Large rock", "location": "<Right> side of field"}}
        ],
        "outcome": {"time_elapsed": 2553, "ticks_lasted": 183, "remaining_rocks": 10, "victim_harm": 300, "success": false}
    })
}

/// Asserts the API's error shape and returns `(code, field)`.
pub async fn error_of(response: Response) -> (u16, String, Option<String>) {
    let status = response.status().as_u16();
    let body: Value = response.json().await.expect("error bodies are JSON");
    let error = &body["error"];
    let code = error["code"].as_str().expect("error.code").to_owned();
    assert!(
        error["message"].as_str().is_some_and(|m| !m.is_empty()),
        "error.message in {body}"
    );
    (status, code, error["field"].as_str().map(str::to_owned))
}
