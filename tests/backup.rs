//! `cpmem export` and `cpmem restore`, run as commands against real stores: the embedded
//! store in a temp dir and JanusGraph (`CPMEM_JANUSGRAPH_URL`) in a fresh namespace. Without
//! a JanusGraph server the JanusGraph tests are skipped loudly (failed under `CI=true`).

mod support {
    // Shared with the conformance suite; this binary uses part of it.
    #[allow(dead_code)]
    pub mod backends;
}

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::Arc;

use cpmem::domain::{
    Actor, CpEmbedding, Outcome, Role, RunOverrides, RunStatus, Status, TrainingRun, Trigger,
};
use cpmem::domain::{AuditAction, AuditEntry, EpisodeOutcome, NewEpisode, PreloadSource};
use cpmem::store::embedded::EmbeddedStore;
use cpmem::store::episodes::ImportedRound;
use cpmem::store::{AuditFilter, PageRequest, PatternFilter, Store};
use serde_json::{Value, json};

use support::backends::{counts_by_status, janusgraph_store, janusgraph_url};

const STUDY_FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../shared/data/co-learning/raw-data.json"
);

/// A store and the environment that points `cpmem` at it.
struct Target {
    store: Arc<dyn Store>,
    env: Vec<(&'static str, String)>,
    _dir: tempfile::TempDir,
}

fn embedded() -> Target {
    let dir = tempfile::tempdir().expect("temp dir");
    let store = EmbeddedStore::open(dir.path()).expect("embedded store opens");
    Target {
        store: Arc::new(store),
        env: vec![
            ("CPMEM_STORE", "embedded".into()),
            ("CPMEM_DATA_DIR", dir.path().display().to_string()),
        ],
        _dir: dir,
    }
}

async fn janusgraph() -> Option<Target> {
    let store = janusgraph_store().await?;
    let dir = tempfile::tempdir().expect("temp dir");
    Some(Target {
        env: vec![
            ("CPMEM_STORE", "janusgraph".into()),
            ("CPMEM_JANUSGRAPH_URL", janusgraph_url()),
            ("CPMEM_JANUSGRAPH_NAMESPACE", store.namespace().to_owned()),
            ("CPMEM_DATA_DIR", dir.path().display().to_string()),
        ],
        store: Arc::new(store),
        _dir: dir,
    })
}

impl Target {
    fn cpmem(&self, args: &[&str]) -> Output {
        std::process::Command::new(env!("CARGO_BIN_EXE_cpmem"))
            .args(args)
            .envs(self.env.iter().map(|(k, v)| (*k, v.as_str())))
            .env("CPMEM_LOG", "warn")
            .output()
            .expect("cpmem runs")
    }

    /// Runs `cpmem` and expects success.
    fn ok(&self, args: &[&str]) -> String {
        let out = self.cpmem(args);
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(out.status.success(), "cpmem {args:?} failed: {text}");
        text
    }

    /// Runs `cpmem` and expects it to fail; answers its stderr.
    fn refused(&self, args: &[&str]) -> String {
        let out = self.cpmem(args);
        assert!(!out.status.success(), "cpmem {args:?} should have failed");
        String::from_utf8_lossy(&out.stderr).into_owned()
    }

    fn export(&self, file: &Path) -> Vec<u8> {
        self.ok(&["export", &file.display().to_string()]);
        std::fs::read(file).expect("the export exists")
    }

    fn restore(&self, file: &Path) {
        self.ok(&["restore", &file.display().to_string()]);
    }
}

fn op() -> Actor {
    Actor {
        name: "backup-operator".into(),
        role: Role::Operator,
    }
}

fn robot() -> Actor {
    Actor {
        name: "rescue-bot".into(),
        role: Role::Robot,
    }
}

/// Something of every kind the store keeps, written through the store's own code paths;
/// answers the secret of a live operator key.
async fn populate(store: &dyn Store) -> String {
    let parsed = cpmem::importer::parse_study(&std::fs::read(STUDY_FILE).expect("study file"))
        .expect("study parses");
    cpmem::importer::store_parsed(store, parsed, &Actor::cli(), |_| {})
        .await
        .expect("import");
    let cps = store
        .list_patterns(&PatternFilter::default(), PageRequest::first(500))
        .await
        .unwrap()
        .items;
    store
        .set_status(cps[0].id, Status::Disabled, "a duplicate of cp 12", &op())
        .await
        .unwrap();
    let mut renamed = cps[1].content.clone();
    renamed.name = cpmem::domain::Text::parse("Renamed \"quoted\" ünïcode", "name").unwrap();
    store
        .update_pattern(cps[1].id, cps[1].version, renamed, &op())
        .await
        .unwrap();
    store
        .delete_pattern(cps[2].id, &Actor::cli())
        .await
        .unwrap();

    let (bot, _) = cpmem::auth::create_key(store, "bot-1", Role::Robot, &Actor::cli())
        .await
        .unwrap();
    let (_, operator) = cpmem::auth::create_key(store, "ops", Role::Operator, &Actor::cli())
        .await
        .unwrap();
    store.revoke_key(bot.id, &Actor::cli()).await.unwrap();

    let episode = store
        .create_episode(
            NewEpisode {
                participant: "4081".into(),
                round: 2,
                condition: Some("memory".into()),
                preload: vec![cps[3].id],
                preload_source: PreloadSource::Pin,
                selection_id: None,
                opened_by: bot.id,
            },
            &robot(),
        )
        .await
        .unwrap();
    let mut defined = cps[4].content.clone();
    defined.cp_num = None;
    defined.outcome = None;
    store
        .create_pattern(defined, Some(episode.id), &robot())
        .await
        .unwrap();
    store
        .record_outcome(
            episode.id,
            Outcome {
                time_elapsed: 1800,
                ticks_lasted: 0,
                remaining_rocks: 0,
                victim_harm: 0,
                success: true,
            },
            &robot(),
        )
        .await
        .unwrap();
    store
        .create_episode(
            NewEpisode {
                participant: "4082".into(),
                round: 1,
                condition: None,
                preload: vec![],
                preload_source: PreloadSource::None,
                selection_id: None,
                opened_by: uuid::Uuid::new_v4(),
            },
            &robot(),
        )
        .await
        .unwrap();
    store
        .import_rounds(
            vec![ImportedRound {
                participant: "4081".into(),
                condition: "C1".into(),
                round: 1,
                outcome: EpisodeOutcome {
                    time_elapsed: Some(1200),
                    remaining_rocks: None,
                    victim_harm: Some(0),
                    success: Some(true),
                },
            }],
            &Actor::cli(),
        )
        .await
        .unwrap();
    for (state, reward) in [("q2|robot", 0.1), ("q2|robot", 0.2), ("q4|human", -1.5)] {
        store.add_reward(state, cps[3].id, reward).await.unwrap();
    }
    store
        .set_preload_pins(&[cps[5].id, cps[3].id], &op())
        .await
        .unwrap();

    for (k, cp) in [(0u32, cps[3].id), (1, cps[5].id)] {
        let mut run = TrainingRun::queued(
            Trigger::Manual,
            "backup-operator",
            RunOverrides {
                epochs: Some(10 + k),
                ..RunOverrides::default()
            },
            cpmem::store::now(),
        );
        store.create_run(&run, &op()).await.unwrap();
        run.status = RunStatus::Running;
        run.change_seq = Some(7);
        run.cps = Some(205);
        run.timings
            .insert("train_seconds".into(), json!(0.123456789));
        run.result =
            Some(json!({"selected": {"cp": cp, "rule": "consensus"}, "final_loss": 0.1 + 0.2}));
        run.selected_cps = vec![cp];
        run.embeddings = vec![CpEmbedding {
            cp,
            cluster: k,
            vector: vec![0.1, -2.5e-7, 3.0],
        }];
        run.finish(RunStatus::Succeeded, None, cpmem::store::now());
        store.save_run(&run).await.unwrap();
        for name in cpmem::domain::RUN_PLOTS {
            let svg = format!(
                "<svg xmlns=\"http://www.w3.org/2000/svg\"><text>{name} & ‘{k}’</text></svg>"
            );
            store.save_plot(run.id, name, &svg).await.unwrap();
        }
        cpmem::jobs::activate(store, run.id, &op()).await.unwrap();
    }
    let unfinished = TrainingRun::queued(
        Trigger::Schedule,
        "schedule",
        RunOverrides::default(),
        cpmem::store::now(),
    );
    store.create_run(&unfinished, &Actor::cli()).await.unwrap();
    let mut interrupted = unfinished.clone();
    interrupted.finish(
        RunStatus::Failed,
        Some("interrupted".into()),
        cpmem::store::now(),
    );
    assert!(
        store
            .save_run_if(&interrupted, RunStatus::Queued)
            .await
            .unwrap()
    );
    store
        .append_audit(
            AuditEntry::new(
                cpmem::store::now(),
                &Actor::cli(),
                AuditAction::RunReject,
                "backup-test",
            )
            .detail(json!({"n": 1.5})),
        )
        .await
        .unwrap();
    operator
}

/// What the store answers through its read methods, beyond what the export holds.
async fn observed(store: &dyn Store) -> Value {
    let cps = store
        .list_patterns(&PatternFilter::default(), PageRequest::first(500))
        .await
        .unwrap()
        .items;
    let audit = store
        .list_audit(&AuditFilter::default(), PageRequest::first(500))
        .await
        .unwrap()
        .items;
    let changes = store.changes_since(0).await.unwrap();
    let feed: Vec<(u64, String, bool)> = changes
        .changes
        .iter()
        .map(|c| (c.seq, c.id.to_string(), c.pattern.is_some()))
        .collect();
    let runs = store.list_runs(PageRequest::first(50)).await.unwrap().items;
    let mut plots = Vec::new();
    for run in &runs {
        for name in cpmem::domain::RUN_PLOTS {
            plots.push(store.get_plot(run.id, name).await.ok());
        }
    }
    let mut episodes = store.finished_episodes().await.unwrap();
    for cp in &cps {
        if let Some(id) = cp.episode_id {
            episodes.push(store.get_episode(id).await.unwrap().unwrap());
        }
    }
    json!({
        "cps": cps,
        // (JanusGraph keeps them on its counter, and a restore recounts them)
        "counts": counts_by_status(store).await,
        "audit": audit,
        "latest": changes.latest,
        "feed": feed,
        "keys": store.list_keys().await.unwrap(),
        "episodes": episodes,
        "rewards": store.reward_table().await.unwrap(),
        "pins": store.preload_pins().await.unwrap(),
        "runs": runs,
        "plots": plots,
        "active": store.active_activation().await.unwrap(),
        "history": store.activation_history().await.unwrap(),
    })
}

fn path(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

#[tokio::test]
async fn embedded_to_janusgraph_and_back_gives_byte_equal_exports() {
    let Some(jg) = janusgraph().await else { return };
    let files = tempfile::tempdir().unwrap();
    let origin = embedded();
    populate(origin.store.as_ref()).await;

    let first = origin.export(&path(&files, "embedded.jsonl"));
    jg.restore(&path(&files, "embedded.jsonl"));
    let second = jg.export(&path(&files, "janusgraph.jsonl"));
    assert!(
        first == second,
        "the JanusGraph export differs from the embedded one"
    );
    assert_eq!(
        observed(jg.store.as_ref()).await,
        observed(origin.store.as_ref()).await
    );

    let back = embedded();
    back.restore(&path(&files, "janusgraph.jsonl"));
    let third = back.export(&path(&files, "back.jsonl"));
    assert!(first == third, "the round trip changed the export");
    assert_eq!(
        observed(back.store.as_ref()).await,
        observed(origin.store.as_ref()).await
    );
}

#[tokio::test]
async fn janusgraph_to_embedded_and_back_with_force_gives_byte_equal_exports() {
    let Some(origin) = janusgraph().await else {
        return;
    };
    let files = tempfile::tempdir().unwrap();
    populate(origin.store.as_ref()).await;
    let before = observed(origin.store.as_ref()).await;

    let first = origin.export(&path(&files, "janusgraph.jsonl"));
    let copy = embedded();
    copy.restore(&path(&files, "janusgraph.jsonl"));
    let second = copy.export(&path(&files, "embedded.jsonl"));
    assert!(
        first == second,
        "the embedded export differs from the JanusGraph one"
    );
    assert_eq!(observed(copy.store.as_ref()).await, before);

    // Back into the original namespace: it holds the same data, so it takes --force, which
    // deletes it all and writes the file's records again.
    let refused = origin.refused(&[
        "restore",
        &path(&files, "embedded.jsonl").display().to_string(),
    ]);
    assert!(
        refused.contains("--force") && refused.contains("209 CPs"),
        "{refused}"
    );
    origin.ok(&[
        "restore",
        "--force",
        &path(&files, "embedded.jsonl").display().to_string(),
    ]);
    let third = origin.export(&path(&files, "again.jsonl"));
    assert!(first == third, "restore --force changed the export");
    assert_eq!(observed(origin.store.as_ref()).await, before);
}

/// A file cut inside a line and one cut at a line break: both refused naming the line, and
/// the store left empty.
async fn truncated_files_are_refused_and_nothing_is_written(target: Target) {
    let source = embedded();
    populate(source.store.as_ref()).await;
    let files = tempfile::tempdir().unwrap();
    let full = source.export(&path(&files, "full.jsonl"));
    let text = String::from_utf8(full).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() > 300, "{} lines", lines.len());

    let kept = lines.len() / 2;
    let at_break: String = lines[..kept].iter().map(|l| format!("{l}\n")).collect();
    let inside = format!("{at_break}{}", &lines[kept][..lines[kept].len() / 2]);
    for (name, cut, line) in [
        ("inside.jsonl", inside, kept + 1),
        ("at-break.jsonl", at_break, kept + 1),
    ] {
        let file = path(&files, name);
        std::fs::write(&file, cut).unwrap();
        let err = target.refused(&["restore", &file.display().to_string()]);
        assert!(err.contains(&format!("line {line}")), "{name}: {err}");
        assert!(
            target.store.contents().await.unwrap().is_empty(),
            "{name}: something was restored"
        );
    }
    // A file from a newer cpmem is refused as such.
    let newer = text.replacen(
        &format!("\"version\":{}", cpmem::backup::VERSION),
        &format!("\"version\":{}", cpmem::backup::VERSION + 1),
        1,
    );
    let file = path(&files, "newer.jsonl");
    std::fs::write(&file, newer).unwrap();
    let err = target.refused(&["restore", &file.display().to_string()]);
    assert!(err.contains("newer"), "{err}");
    assert!(target.store.contents().await.unwrap().is_empty());
}

#[tokio::test]
async fn truncated_files_are_refused_and_nothing_is_written_embedded() {
    truncated_files_are_refused_and_nothing_is_written(embedded()).await;
}

#[tokio::test]
async fn truncated_files_are_refused_and_nothing_is_written_janusgraph() {
    let Some(target) = janusgraph().await else {
        return;
    };
    truncated_files_are_refused_and_nothing_is_written(target).await;
}

#[tokio::test]
async fn a_store_that_holds_data_is_refused_and_left_alone() {
    let source = embedded();
    populate(source.store.as_ref()).await;
    let files = tempfile::tempdir().unwrap();
    let file = path(&files, "full.jsonl");
    source.export(&file);

    let target = embedded();
    cpmem::auth::create_key(target.store.as_ref(), "only", Role::Admin, &Actor::cli())
        .await
        .unwrap();
    let before = observed(target.store.as_ref()).await;
    let err = target.refused(&["restore", &file.display().to_string()]);
    assert!(
        err.contains("1 API keys") && err.contains("nothing was restored"),
        "{err}"
    );
    assert_eq!(observed(target.store.as_ref()).await, before);
}

/// The service on `data_dir` (embedded), on a free port; answers its base URL.
async fn serve(data_dir: &Path) -> String {
    let env: Vec<(&str, String)> = vec![
        ("bind", "127.0.0.1:0".into()),
        ("data_dir", data_dir.display().to_string()),
        ("store", "embedded".into()),
        ("log", "off".into()),
    ];
    let settings = cpmem::config::Settings::from_layers(None, &env, &[]).expect("settings");
    let app = cpmem::startup::Application::build(settings)
        .await
        .expect("app builds");
    let base = format!("http://127.0.0.1:{}", app.port());
    tokio::spawn(app.run_until_stopped());
    base
}

/// A restore into the store of a running service reaches its match index through the
/// change feed, and an export taken while robots write is a complete file.
#[tokio::test]
async fn both_commands_work_beside_a_running_service() {
    let source = embedded();
    let operator = populate(source.store.as_ref()).await;
    let files = tempfile::tempdir().unwrap();
    let file = path(&files, "full.jsonl");
    source.export(&file);

    let target = embedded();
    let base = serve(target._dir.path()).await;
    let client = reqwest::Client::new();
    let tick = json!({"facts": [{"object": "Large rock", "location": "Top of rock pile"}]});
    let matched = || async {
        let response = client
            .post(format!("{base}/v1/match"))
            .bearer_auth(&operator)
            .json(&tick)
            .send()
            .await
            .unwrap();
        if response.status() != 200 {
            return None;
        }
        response.json::<Value>().await.unwrap()["total"].as_u64()
    };
    assert_eq!(
        matched().await,
        None,
        "the key is not in the empty store yet"
    );

    target.restore(&file);
    let mut total = None;
    for _ in 0..40 {
        total = matched().await.filter(|n| *n > 0);
        if total.is_some() {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    }
    assert!(
        total.is_some(),
        "the running service never matched a restored CP"
    );

    // Export while a robot opens episodes: the file is complete and restores.
    let writer = {
        let (client, base, operator) = (client.clone(), base.clone(), operator.clone());
        tokio::spawn(async move {
            for round in 1..=40 {
                let body = json!({"participant": 4081, "round": round, "condition": "memory"});
                let response = client
                    .post(format!("{base}/v1/episodes"))
                    .bearer_auth(&operator)
                    .json(&body)
                    .send()
                    .await
                    .unwrap();
                assert!(response.status().is_success(), "{}", response.status());
            }
        })
    };
    let during = target.export(&path(&files, "during.jsonl"));
    writer.await.unwrap();
    let copy = embedded();
    copy.restore(&path(&files, "during.jsonl"));
    assert!(copy.export(&path(&files, "copy.jsonl")) == during);
}
