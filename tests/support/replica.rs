//! cpmem replicas as real processes on one JanusGraph namespace, for the cluster tests:
//! started, killed with SIGKILL and restarted like an operator would.

use std::net::TcpListener;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use reqwest::{Method, RequestBuilder, Response};
use serde_json::Value;

/// The first admin key of every replica of a namespace (`CPMEM_ADMIN_KEY`).
pub const ADMIN_KEY: &str = "cpmem_clustertestadminkey000000000000000000000000";

/// How the replicas of one test are started.
#[derive(Clone)]
pub struct Cluster {
    pub url: String,
    pub namespace: String,
    /// Extra `CPMEM_*` variables every replica gets.
    pub env: Vec<(String, String)>,
}

pub struct Replica {
    pub id: String,
    pub base: String,
    port: u16,
    cluster: Cluster,
    child: Option<Child>,
    client: reqwest::Client,
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

impl Cluster {
    pub fn new(url: &str, env: &[(&str, &str)]) -> Self {
        Self {
            url: url.to_owned(),
            namespace: format!("cluster-{}", uuid::Uuid::new_v4().simple()),
            env: env
                .iter()
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect(),
        }
    }

    /// Starts replica `id` and waits until it answers `/ready` with 200.
    pub async fn start(&self, id: &str) -> Replica {
        let port = free_port();
        let mut replica = Replica {
            id: id.to_owned(),
            base: format!("http://127.0.0.1:{port}"),
            port,
            cluster: self.clone(),
            child: None,
            client: reqwest::Client::new(),
        };
        replica.spawn().await;
        replica
    }
}

impl Replica {
    async fn spawn(&mut self) {
        let data_dir =
            std::env::temp_dir().join(format!("cpmem-{}-{}", self.cluster.namespace, self.id));
        let model_dir = std::env::var("CPMEM_MODEL_DIR").unwrap_or_else(|_| {
            concat!(env!("CARGO_MANIFEST_DIR"), "/models/all-MiniLM-L6-v2").to_owned()
        });
        let mut command = Command::new(env!("CARGO_BIN_EXE_cpmem"));
        command
            .args(["serve", "--bind", &format!("127.0.0.1:{}", self.port)])
            .arg("--data-dir")
            .arg(&data_dir)
            .env("CPMEM_STORE", "janusgraph")
            .env("CPMEM_JANUSGRAPH_URL", &self.cluster.url)
            .env("CPMEM_JANUSGRAPH_NAMESPACE", &self.cluster.namespace)
            .env("CPMEM_REPLICA_ID", &self.id)
            .env("CPMEM_ADMIN_KEY", ADMIN_KEY)
            .env("CPMEM_MODEL_DIR", model_dir)
            .env("CPMEM_LIMITS_ROBOT_RATE", "0")
            .env("CPMEM_LIMITS_KEY_RATE", "0")
            // The study's import takes 25 s and more on a loaded 3-node cluster.
            .env("CPMEM_REQUEST_TIMEOUT_SECS", "300")
            .env(
                "CPMEM_LOG",
                std::env::var("TEST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .envs(self.cluster.env.iter().map(|(k, v)| (k, v)))
            .stdout(Stdio::null());
        self.child = Some(command.spawn().expect("the cpmem binary starts"));
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            let ready = self
                .client
                .get(format!("{}/ready", self.base))
                .send()
                .await
                .is_ok_and(|r| r.status() == 200);
            if ready {
                return;
            }
            if let Some(status) = self.child.as_mut().unwrap().try_wait().unwrap() {
                panic!("replica {} exited while starting: {status}", self.id);
            }
            assert!(
                Instant::now() < deadline,
                "replica {} did not answer /ready within 120 s",
                self.id
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    /// SIGKILL: no shutdown, no lease released.
    pub fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    /// Kill, then start again on the same port (a new process, so a new replica id suffix
    /// is not needed: the id is configured).
    pub async fn restart(&mut self) {
        self.kill();
        self.spawn().await;
    }

    pub fn request(&self, method: Method, path: &str, key: &str) -> RequestBuilder {
        self.client
            .request(method, format!("{}{path}", self.base))
            .bearer_auth(key)
            .timeout(Duration::from_secs(60))
    }

    pub async fn send(
        &self,
        method: Method,
        path: &str,
        key: &str,
        body: Option<&Value>,
    ) -> Response {
        let mut request = self.request(method, path, key);
        if let Some(body) = body {
            request = request.json(body);
        }
        request.send().await.expect("the replica answers")
    }

    /// An admin request that must succeed; its JSON body.
    pub async fn admin(&self, method: Method, path: &str, body: Option<&Value>) -> Value {
        let response = self.send(method.clone(), path, ADMIN_KEY, body).await;
        let status = response.status();
        let text = response.text().await.unwrap();
        assert!(
            status.is_success(),
            "{method} {path} on {}: {status} {text}",
            self.id
        );
        if text.is_empty() {
            Value::Null
        } else {
            serde_json::from_str(&text).unwrap()
        }
    }
}

impl Drop for Replica {
    // A failing assertion must not leave a replica running.
    fn drop(&mut self) {
        self.kill();
    }
}
