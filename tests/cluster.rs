//! cpmem replicas on one JanusGraph over a real 3-node Cassandra cluster, proven by killing
//! Cassandra nodes and replicas. Needs `scripts/cluster.sh start` (JanusGraph on CQL at
//! `CPMEM_CLUSTER_URL`, default ws://127.0.0.1:8184/gremlin). Without it each test says so
//! and returns, except under `CI=true`, where that is a failure.
//!
//! Each test runs its replicas as processes (`cpmem serve`) on a namespace of its own.

mod support {
    pub mod replica;
}

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::{Value, json};

use support::replica::{ADMIN_KEY, Cluster, Replica};

/// Short, so a dead trainer is noticed quickly in a test; long enough for renewals on a
/// loaded 2-core machine running three Cassandra nodes (6 s ran out under CI's load).
const LEASE_SECS: &str = "12";

/// One test at a time, whatever `--test-threads` says: they share one cluster, and one of
/// them kills a node of it.
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

fn cluster_url() -> String {
    std::env::var("CPMEM_CLUSTER_URL").unwrap_or_else(|_| "ws://127.0.0.1:8184/gremlin".into())
}

fn cluster_script(args: &[&str]) {
    let status =
        std::process::Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/cluster.sh"))
            .args(args)
            .status()
            .expect("scripts/cluster.sh runs");
    assert!(status.success(), "scripts/cluster.sh {args:?} failed");
}

/// The cluster's JanusGraph, or `None` (after a loud message) when it does not answer.
async fn cluster(env: &[(&str, &str)]) -> Option<Cluster> {
    let url = cluster_url();
    let hostport = url
        .trim_start_matches("ws://")
        .trim_end_matches("/gremlin")
        .to_owned();
    if tokio::net::TcpStream::connect(&hostport).await.is_err() {
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!(
                "CI=true and no JanusGraph cluster answers at {url}: run scripts/cluster.sh start"
            );
        }
        eprintln!(
            "\n!!!!!!!! SKIPPED: no JanusGraph cluster at {url}.\n\
             !!!!!!!! Start one with scripts/cluster.sh start (CI=true makes this a failure).\n"
        );
        return None;
    }
    let mut all = vec![("CPMEM_TRAINING_LEASE_SECS", LEASE_SECS)];
    all.extend_from_slice(env);
    Some(Cluster::new(&url, &all))
}

/// The study's CPs imported through `replica`. The first write to a fresh keyspace can take
/// longer than the call limit (JanusGraph claims its id blocks then), which the API answers
/// 503 `outcome_unknown`; an import is idempotent by cp_num, so it is sent again, as the
/// answer tells a client to.
async fn import_study(replica: &Replica) {
    let path = std::env::var("CPMEM_STUDY_DATA").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/co-learning").into()
    });
    let study = std::fs::read(format!("{path}/raw-data.json")).expect("the study's CP export");
    let started = Instant::now();
    for attempt in 1.. {
        let response = replica
            .request(Method::POST, "/v1/import", ADMIN_KEY)
            .header("content-type", "application/json")
            .body(study.clone())
            .timeout(Duration::from_secs(600))
            .send()
            .await
            .unwrap();
        let status = response.status();
        let body = response.text().await.unwrap();
        if status == 503 && body.contains("outcome_unknown") && attempt < 3 {
            eprintln!(
                "import through {} answered 503 outcome_unknown; again",
                replica.id
            );
            continue;
        }
        assert_eq!(status, 200, "{body}");
        break;
    }
    eprintln!(
        "import of the study through {}: {:.1} s",
        replica.id,
        started.elapsed().as_secs_f64()
    );
}

async fn robot_key(replica: &Replica) -> String {
    let created = replica
        .admin(
            Method::POST,
            "/v1/keys",
            Some(&json!({"name": "cluster-robot", "role": "robot"})),
        )
        .await;
    created["secret"].as_str().unwrap().to_owned()
}

async fn cp_by_num(replica: &Replica, cp_num: u32) -> Value {
    let page = replica
        .admin(Method::GET, &format!("/v1/cps?cp_num={cp_num}"), None)
        .await;
    page["items"][0].clone()
}

/// The ids a tick with `facts` matches on `replica`.
async fn matched(replica: &Replica, robot: &str, facts: &Value) -> Vec<String> {
    let answer = replica
        .send(
            Method::POST,
            "/v1/match",
            robot,
            Some(&json!({"facts": facts, "limit": 100000})),
        )
        .await;
    assert_eq!(answer.status(), 200);
    let answer: Value = answer.json().await.unwrap();
    answer["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_str().unwrap().to_owned())
        .collect()
}

/// A GET that may meet a 503 while a node rejoins (reads at QUORUM can time out while it
/// catches up); retried for up to a minute, counting the 503s.
async fn read_back(replica: &Replica, path: &str, unavailable: &mut u32) -> Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let response = replica.send(Method::GET, path, ADMIN_KEY, None).await;
        match response.status().as_u16() {
            200 => return response.json().await.unwrap(),
            503 if Instant::now() < deadline => *unavailable += 1,
            other => panic!(
                "GET {path} on {}: {other} {}",
                replica.id,
                response.text().await.unwrap()
            ),
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

async fn run_of(replica: &Replica, id: &str) -> Value {
    replica
        .admin(Method::GET, &format!("/v1/training-runs/{id}"), None)
        .await
}

async fn wait_run(
    replica: &Replica,
    id: &str,
    done: impl Fn(&Value) -> bool,
    within: Duration,
) -> Value {
    let deadline = Instant::now() + within;
    loop {
        let run = run_of(replica, id).await;
        if done(&run) {
            return run;
        }
        assert!(
            Instant::now() < deadline,
            "run {id} on {}: {run}",
            replica.id
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

fn finished(run: &Value) -> bool {
    ["succeeded", "failed", "cancelled"].contains(&run["status"].as_str().unwrap())
}

async fn start_run(replica: &Replica, body: Value) -> String {
    let run = replica
        .admin(Method::POST, "/v1/training-runs", Some(&body))
        .await;
    run["id"].as_str().unwrap().to_owned()
}

/// A short run (few epochs, one seed) trained to success and activated through `replica`;
/// the activated CPs.
async fn train_and_activate(replica: &Replica) -> Value {
    let id = start_run(replica, json!({"epochs": 20, "runs": 1})).await;
    let run = wait_run(replica, &id, finished, Duration::from_secs(600)).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    replica
        .admin(
            Method::POST,
            &format!("/v1/training-runs/{id}/activate"),
            Some(&json!({})),
        )
        .await;
    let selection = replica.admin(Method::GET, "/v1/selection", None).await;
    selection["active"].clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replicas_share_cps_disables_and_the_selection() {
    let _serial = ONE_AT_A_TIME.lock().await;
    let Some(cluster) = cluster(&[]).await else {
        return;
    };
    let a = cluster.start("a").await;
    let b = cluster.start("b").await;
    import_study(&a).await;
    let robot = robot_key(&a).await;

    // Imported through A, listed and matched through B.
    let count = b.admin(Method::GET, "/v1/cps/count", None).await;
    assert_eq!(count["count"], 209, "{count}");
    let cp = cp_by_num(&b, 40).await;
    let id = cp["id"].as_str().unwrap().to_owned();
    let facts = cp["situation"].clone();
    // Each replica's index follows the change feed on its own poll, A's included. The first
    // poll after a bulk import reads all 209 CPs at QUORUM: under CI's load that took A more
    // than the 10 s the two replicas once shared. A poll can also pass a CP whose rows were
    // still landing; the index reads that stretch again 1 s and 15 s on
    // (`matching::live::REREAD_AFTER`). The 1 s promise is for a change, below.
    let imported = Instant::now();
    for (name, replica) in [("B", &b), ("A", &a)] {
        while !matched(replica, &robot, &facts).await.contains(&id) {
            assert!(
                imported.elapsed() < Duration::from_secs(60),
                "{name} never indexed CP 40"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        eprintln!(
            "{name} matched the imported CP 40 {} ms after the import",
            imported.elapsed().as_millis()
        );
    }

    // Disabled on B: A stops matching it.
    b.admin(
        Method::POST,
        &format!("/v1/cps/{id}/disable"),
        Some(&json!({"reason": "cluster test"})),
    )
    .await;
    let disabled = Instant::now();
    while matched(&a, &robot, &facts).await.contains(&id) {
        tokio::time::sleep(Duration::from_millis(20)).await;
        assert!(
            disabled.elapsed() < Duration::from_secs(5),
            "A still matches the CP disabled on B"
        );
    }
    let took = disabled.elapsed();
    eprintln!(
        "a disable on B reached A's tick index after {} ms",
        took.as_millis()
    );
    // The service polls its store every 250 ms: 1 s is the promise, with room for a busy CI.
    assert!(took < Duration::from_secs(2), "took {took:?}");

    // One cp_num written through A and B at the same instant: one of them gets it.
    for attempt in 0..5 {
        let cp_num = 9000 + attempt;
        let body = json!({
            "cp_num": cp_num,
            "name": format!("raced {cp_num}"),
            "situation": [{"object": "Large rock", "location": "Top of rock pile"}],
            "steps": [{"robot": {"action": "Wait"}}]
        });
        let (on_a, on_b) = tokio::join!(
            a.send(Method::POST, "/v1/cps", ADMIN_KEY, Some(&body)),
            b.send(Method::POST, "/v1/cps", ADMIN_KEY, Some(&body))
        );
        let mut statuses = [on_a.status().as_u16(), on_b.status().as_u16()];
        statuses.sort();
        assert_eq!(
            statuses,
            [201, 409],
            "cp_num {cp_num} through two replicas at once"
        );
        let page = b
            .admin(Method::GET, &format!("/v1/cps?cp_num={cp_num}"), None)
            .await;
        assert_eq!(page["items"].as_array().unwrap().len(), 1, "{page}");
    }

    // Activated on A: an episode opened on B preloads its pick.
    let active = train_and_activate(&a).await;
    let episode = b
        .send(
            Method::POST,
            "/v1/episodes",
            &robot,
            Some(&json!({"participant": 4081, "round": 2, "condition": "memory"})),
        )
        .await;
    assert_eq!(episode.status(), 201);
    let episode: Value = episode.json().await.unwrap();
    let preloaded: Vec<&str> = episode["preload"]
        .as_array()
        .unwrap()
        .iter()
        .map(|cp| cp["id"].as_str().unwrap())
        .collect();
    let picked: Vec<&str> = active["cps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|id| id.as_str().unwrap())
        .collect();
    assert!(!picked.is_empty());
    assert_eq!(preloaded, picked, "B preloads the selection activated on A");

    // Each replica names itself in its metrics.
    for replica in [&a, &b] {
        let metrics = replica
            .request(Method::GET, "/metrics", ADMIN_KEY)
            .send()
            .await
            .unwrap()
            .text()
            .await
            .unwrap();
        let named = format!("replica=\"{}\"", replica.id);
        assert!(
            metrics
                .lines()
                .any(|line| line.starts_with("cpmem_replica_info{") && line.contains(&named)),
            "{}'s metrics name it",
            replica.id
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_replica_trains_at_a_time_and_a_dead_trainers_run_is_interrupted_by_the_other() {
    let _serial = ONE_AT_A_TIME.lock().await;
    let Some(cluster) = cluster(&[]).await else {
        return;
    };
    let mut a = cluster.start("a").await;
    let mut b = cluster.start("b").await;
    import_study(&a).await;
    let active = train_and_activate(&a).await;

    // Requested on A and on B at once: one executes, the other waits its turn.
    let long = json!({"epochs": 100_000, "runs": 5});
    let (first, second) = tokio::join!(start_run(&a, long.clone()), start_run(&b, long.clone()));
    let deadline = Instant::now() + Duration::from_secs(120);
    let (running, waiting) = loop {
        let (one, two) = (run_of(&a, &first).await, run_of(&b, &second).await);
        let statuses = (
            one["status"].as_str().unwrap(),
            two["status"].as_str().unwrap(),
        );
        assert_ne!(
            statuses,
            ("running", "running"),
            "two runs executing at once"
        );
        match statuses {
            ("running", "queued") => break (one, two),
            ("queued", "running") => break (two, one),
            _ => {}
        }
        assert!(Instant::now() < deadline, "no run started: {one} {two}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    // For a while, too: the waiting run stays queued while the other trains.
    for _ in 0..10 {
        tokio::time::sleep(Duration::from_millis(300)).await;
        let waiting_now = run_of(&a, waiting["id"].as_str().unwrap()).await;
        assert_eq!(waiting_now["status"], "queued", "{waiting_now}");
    }
    let executor = running["replica"].as_str().unwrap().to_owned();
    let running_id = running["id"].as_str().unwrap().to_owned();
    let waiting_id = waiting["id"].as_str().unwrap().to_owned();
    let (dead, survivor) = if executor == "a" {
        (&mut a, &b)
    } else {
        (&mut b, &a)
    };

    // The executing replica dies: the other marks its run interrupted within the lease.
    dead.kill();
    let killed = Instant::now();
    let lease = Duration::from_secs(LEASE_SECS.parse().unwrap());
    let run = wait_run(survivor, &running_id, finished, lease * 3).await;
    let noticed = killed.elapsed();
    assert_eq!(run["status"], "failed");
    assert_eq!(run["reason"], "interrupted");
    eprintln!(
        "a killed trainer's run was marked interrupted after {} ms (lease {lease:?})",
        noticed.as_millis()
    );
    assert!(
        noticed < lease + Duration::from_secs(5),
        "noticed after {noticed:?}"
    );

    // The waiting run now executes on the survivor; stop it, and a new run succeeds there.
    let next = wait_run(
        survivor,
        &waiting_id,
        |r| r["status"] != "queued",
        Duration::from_secs(60),
    )
    .await;
    assert_eq!(next["replica"], survivor.id.as_str(), "{next}");
    // Cancelled through the restarted replica, which does not execute it: the executing
    // one sees the request at its next lease renewal.
    dead.restart().await;
    dead.admin(
        Method::POST,
        &format!("/v1/training-runs/{waiting_id}/cancel"),
        Some(&json!({})),
    )
    .await;
    let cancelled = wait_run(survivor, &waiting_id, finished, Duration::from_secs(60)).await;
    assert_eq!(cancelled["status"], "cancelled", "{cancelled}");
    let fresh = start_run(survivor, json!({"epochs": 20, "runs": 1})).await;
    let fresh = wait_run(survivor, &fresh, finished, Duration::from_secs(600)).await;
    assert_eq!(fresh["status"], "succeeded", "{fresh}");
    // Either live replica may take it: the restarted one competes for the lease again.
    let executed_by = fresh["replica"].as_str().unwrap();
    assert!(
        [survivor.id.as_str(), dead.id.as_str()].contains(&executed_by),
        "{fresh}"
    );

    // The active selection never changed.
    let selection = survivor.admin(Method::GET, "/v1/selection", None).await;
    assert_eq!(selection["active"]["id"], active["id"]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_restarting_replica_leaves_the_other_replicas_run_running_to_success() {
    let _serial = ONE_AT_A_TIME.lock().await;
    let Some(cluster) = cluster(&[]).await else {
        return;
    };
    let mut a = cluster.start("a").await;
    let mut b = cluster.start("b").await;
    import_study(&a).await;
    // Long enough to outlive the peer's restart and a whole lease, short enough to finish.
    let id = start_run(&a, json!({"epochs": 6000, "runs": 1})).await;
    let running = wait_run(
        &a,
        &id,
        |r| r["status"] == "running",
        Duration::from_secs(120),
    )
    .await;
    // Either replica may have taken the lease (both watch the queue): restart the other.
    let executor = running["replica"].as_str().unwrap().to_owned();
    let peer = if executor == a.id { &mut b } else { &mut a };
    peer.restart().await;
    let lease = Duration::from_secs(LEASE_SECS.parse().unwrap());
    tokio::time::sleep(lease + Duration::from_secs(2)).await;
    let meanwhile = run_of(peer, &id).await;
    assert!(
        ["running", "succeeded"].contains(&meanwhile["status"].as_str().unwrap()),
        "{}'s restart must not interrupt {executor}'s run: {meanwhile}",
        peer.id
    );
    let run = wait_run(peer, &id, finished, Duration::from_secs(900)).await;
    assert_eq!(run["status"], "succeeded", "{run}");
    assert_eq!(run["replica"], executor.as_str());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_replicas_file_one_scheduled_run_per_period() {
    const PERIOD_SECS: i64 = 6;
    let period = PERIOD_SECS.to_string();
    let _serial = ONE_AT_A_TIME.lock().await;
    let Some(cluster) = cluster(&[
        ("CPMEM_TRAINING_INTERVAL_SECS", period.as_str()),
        ("CPMEM_TRAINING_MIN_NEW_CPS", "1"),
        ("CPMEM_TRAINING_EPOCHS", "20"),
        ("CPMEM_TRAINING_RUNS", "1"),
    ])
    .await
    else {
        return;
    };
    let a = cluster.start("a").await;
    let b = cluster.start("b").await;
    let c = cluster.start("c").await;
    // A change in every period, through each replica in turn.
    let watch = Instant::now() + Duration::from_secs(5 * PERIOD_SECS as u64);
    let mut n = 0;
    while Instant::now() < watch {
        let replica = [&a, &b, &c][n % 3];
        let mut cp = json!({
            "name": format!("scheduled change {n}"),
            "situation": [{"object": "Large rock", "location": "Top of rock pile"}],
            "steps": [{"robot": {"action": "Pick up <object> in <location>", "object": "Large rock", "location": "Top of rock pile"}}]
        });
        cp["round"] = json!(1);
        replica.admin(Method::POST, "/v1/cps", Some(&cp)).await;
        n += 1;
        tokio::time::sleep(Duration::from_secs(1)).await;
    }
    let runs = a
        .admin(Method::GET, "/v1/training-runs?limit=100", None)
        .await;
    let runs = runs["items"].as_array().unwrap();
    let mut periods: Vec<i64> = runs
        .iter()
        .map(|run| {
            assert_eq!(run["trigger"], "schedule", "{run}");
            let at =
                chrono::DateTime::parse_from_rfc3339(run["created_at"].as_str().unwrap()).unwrap();
            at.timestamp() / PERIOD_SECS
        })
        .collect();
    eprintln!("{} scheduled runs over {} periods", runs.len(), 5);
    let filed = periods.len();
    periods.dedup();
    assert_eq!(periods.len(), filed, "two runs in one period: {runs:?}");
    assert!(filed >= 2, "the schedule filed {filed} runs in 5 periods");
}

/// Writes through both replicas while one Cassandra node is killed and restarted: ticks
/// answer throughout, and every acknowledged write reads back as acknowledged.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cassandra_node_killed_under_writes_loses_nothing_acknowledged() {
    let _serial = ONE_AT_A_TIME.lock().await;
    let Some(cluster) = cluster(&[]).await else {
        return;
    };
    let a = Arc::new(cluster.start("a").await);
    let b = Arc::new(cluster.start("b").await);
    let robot = robot_key(&a).await;
    let probe = a
        .admin(
            Method::POST,
            "/v1/cps",
            Some(&json!({
                "name": "tick probe",
                "situation": [{"object": "Large rock", "location": "Top of rock pile"}],
                "steps": [{"robot": {"action": "Pick up <object> in <location>", "object": "Large rock", "location": "Top of rock pile"}}]
            })),
        )
        .await;
    let facts = probe["situation"].clone();

    let stop = Arc::new(AtomicBool::new(false));
    let ticks: Vec<_> = [a.clone(), b.clone()]
        .into_iter()
        .map(|replica| {
            let (stop, robot, facts) = (stop.clone(), robot.clone(), facts.clone());
            tokio::spawn(async move {
                let mut statuses = Vec::new();
                while !stop.load(Ordering::Relaxed) {
                    let answer = replica
                        .request(Method::POST, "/v1/match", &robot)
                        .json(&json!({"facts": facts}))
                        .send()
                        .await
                        .map(|r| r.status().as_u16())
                        .unwrap_or(0);
                    statuses.push(answer);
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                statuses
            })
        })
        .collect();

    /// A CP written in an episode, and what its writes answered.
    #[derive(Debug)]
    struct Acked {
        cp: String,
        name: String,
        version: u64,
        /// The episode outcome's `time_elapsed`, when the outcome was acknowledged.
        outcome: Option<u64>,
        /// Created while node 2 was down.
        node_down: bool,
    }
    let node_down = Arc::new(AtomicBool::new(false));
    let acked_while_down = Arc::new(AtomicUsize::new(0));
    let writers: Vec<_> = [a.clone(), b.clone()]
        .into_iter()
        .enumerate()
        .map(|(w, replica)| {
            let (stop, robot, node_down, acked_while_down) = (
                stop.clone(),
                robot.clone(),
                node_down.clone(),
                acked_while_down.clone(),
            );
            tokio::spawn(async move {
                let (mut acked, mut refused) = (Vec::new(), Vec::new());
                let mut i = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    i += 1;
                    let opened = replica
                        .request(Method::POST, "/v1/episodes", &robot)
                        .json(&json!({"participant": 4081, "round": 2}))
                        .send()
                        .await
                        .unwrap();
                    if opened.status() != 201 {
                        refused.push(opened.status().as_u16());
                        continue;
                    }
                    let episode: Value = opened.json().await.unwrap();
                    let episode = episode["id"].as_str().unwrap().to_owned();
                    let name = format!("burst {w}-{i}");
                    let created = replica
                        .request(Method::POST, &format!("/v1/episodes/{episode}/cps"), &robot)
                        .json(&json!({
                            "name": name,
                            "situation": [{"object": "Brown rock", "location": "Top of rock pile"}],
                            "steps": [{"robot": {"action": "Wait"}}]
                        }))
                        .send()
                        .await
                        .unwrap();
                    if created.status() != 201 {
                        refused.push(created.status().as_u16());
                        continue;
                    }
                    let cp: Value = created.json().await.unwrap();
                    let id = cp["id"].as_str().unwrap().to_owned();
                    let mut record = Acked {
                        cp: id.clone(),
                        name: name.clone(),
                        version: 1,
                        outcome: None,
                        node_down: node_down.load(Ordering::Relaxed),
                    };
                    let renamed = format!("{name} renamed");
                    let patched = replica
                        .request(Method::PATCH, &format!("/v1/cps/{id}"), ADMIN_KEY)
                        .header("if-match", "1")
                        .json(&json!({"name": renamed}))
                        .send()
                        .await
                        .unwrap();
                    match patched.status().as_u16() {
                        200 => {
                            let cp: Value = patched.json().await.unwrap();
                            record.name = renamed;
                            record.version = cp["version"].as_u64().unwrap();
                        }
                        other => refused.push(other),
                    }
                    let elapsed = 1000 + i;
                    let outcome = replica
                        .request(Method::POST, &format!("/v1/episodes/{episode}/outcome"), &robot)
                        .json(&json!({"time_elapsed": elapsed, "remaining_rocks": 0, "victim_harm": 0, "success": true}))
                        .send()
                        .await
                        .unwrap();
                    match outcome.status().as_u16() {
                        200 => record.outcome = Some(elapsed),
                        other => refused.push(other),
                    }
                    if record.node_down {
                        acked_while_down.fetch_add(1, Ordering::Relaxed);
                    }
                    acked.push(record);
                }
                (acked, refused)
            })
        })
        .collect();

    tokio::time::sleep(Duration::from_secs(5)).await;
    cluster_script(&["kill-node", "2"]);
    node_down.store(true, Ordering::Relaxed);
    let killed = Instant::now();
    // Writes go on for at least 15 s with the node down, and until a few CPs have landed then:
    // on a loaded machine one CP's four writes can take seconds on the cluster. The bound
    // keeps a cluster that stopped taking writes a failure, not a hang.
    while killed.elapsed() < Duration::from_secs(15)
        || (acked_while_down.load(Ordering::Relaxed) < 3
            && killed.elapsed() < Duration::from_secs(120))
    {
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    stop.store(true, Ordering::Relaxed);
    let mut acked = Vec::new();
    let mut refused = Vec::new();
    for writer in writers {
        let (more_acked, more_refused) = writer.await.unwrap();
        acked.extend(more_acked);
        refused.extend(more_refused);
    }
    for ticker in ticks {
        let statuses = ticker.await.unwrap();
        assert!(statuses.len() > 100, "ticks ran: {}", statuses.len());
        assert!(
            statuses.iter().all(|s| *s == 200),
            "a tick failed: {:?}",
            statuses.iter().filter(|s| **s != 200).collect::<Vec<_>>()
        );
    }
    eprintln!(
        "{} CPs and {} outcomes acknowledged, {} writes refused {:?}, node 2 down for the last {} s",
        acked.len(),
        acked.iter().filter(|r| r.outcome.is_some()).count(),
        refused.len(),
        refused,
        killed.elapsed().as_secs()
    );
    assert!(
        refused.iter().all(|s| *s == 503),
        "only outages may refuse a write: {refused:?}"
    );
    let while_down = acked.iter().filter(|r| r.node_down).count();
    assert!(
        while_down >= 3,
        "writes kept succeeding at QUORUM with 2 of 3 nodes: {while_down}"
    );

    cluster_script(&["start-node", "2"]);
    // Every acknowledged write reads back exactly, through both replicas, after the node rejoined.
    let mut unavailable = 0;
    for replica in [&a, &b] {
        for record in &acked {
            let cp = read_back(replica, &format!("/v1/cps/{}", record.cp), &mut unavailable).await;
            assert_eq!(cp["name"], record.name.as_str(), "{record:?}: {cp}");
            // The outcome fills the CP after the rename, raising its version once more.
            assert!(
                cp["version"].as_u64().unwrap() >= record.version,
                "{record:?}: {cp}"
            );
            if let Some(elapsed) = record.outcome {
                assert_eq!(cp["outcome"]["time_elapsed"], elapsed, "{record:?}: {cp}");
            }
        }
    }
    // Nothing duplicated: each name once.
    let listed = read_back(&a, "/v1/cps?limit=500", &mut unavailable).await;
    eprintln!("read back after the rejoin with {unavailable} answers 503 on the way");
    let mut names: Vec<&str> = listed["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|cp| cp["name"].as_str().unwrap())
        .filter(|name| name.starts_with("burst "))
        .collect();
    let total = names.len();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), total, "a CP stored twice");
    assert!(
        total >= acked.len(),
        "{total} stored, {} acknowledged",
        acked.len()
    );
}
