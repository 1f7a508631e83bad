//! What only the JanusGraph store has: the paper's graph after `cpmem import`, counted
//! with Gremlin, and the schema migrations. Needs a server (`scripts/janusgraph.sh start`,
//! `CPMEM_JANUSGRAPH_URL`); skipped loudly without one, failed under `CI=true`.

mod support {
    // Shared with the conformance suite; this binary uses only the JanusGraph half.
    #[allow(dead_code)]
    pub mod backends;
}

use std::collections::{BTreeMap, BTreeSet};

use cpmem::store::janusgraph::{JanusGraphStore, migrate};
use cpmem::store::{PatternStore, StoreError};
use serde_json::{Value, json};

use support::backends::{
    counts_by_status, fresh_namespace, janusgraph_settings, janusgraph_store, janusgraph_url,
};

/// The study's CP export, in the folder `CPMEM_STUDY_DATA` names.
fn study_file() -> std::path::PathBuf {
    let dir = cpmem::config::study_data_dir();
    cpmem::config::study_file(&dir, cpmem::config::STUDY_CPS).unwrap_or_else(|e| panic!("{e}"))
}

/// Held by the tests that write many vertices: side by side under BerkeleyJE's SERIALIZABLE
/// they wait on each other's locks (a full scan of the graph there once made this file take
/// 199 s instead of 21).
static BULK: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// Vertex and edge counts of one namespace's CP graphs, by label.
const COUNTS: &str = r#"
d = new groovy.json.JsonSlurper().parseText(p)
cps = { g.V().has('cp', 'ns', d.ns) }
groovy.json.JsonOutput.toJson([
  cp: cps().count().next(),
  situation: cps().out('has_situation').count().next(),
  actions: cps().out('has_situation').out().groupCount().by(T.label).next(),
  action_edges: cps().out('has_situation').outE().groupCount().by(T.label).next(),
  has_cp_from: cps().inE('has_cp').outV().groupCount().by(T.label).next(),
  listed_from: cps().inE('listed').outV().groupCount().by(T.label).next(),
  robot: g.V().has('robot', 'ns', d.ns).count().next(),
  // By name, through the (ns, name) index: `has('participant', 'ns', …)` alone has no index
  // and reads every vertex of the server, which on a server that has kept many test runs
  // took longer than the call limit.
  participant: d.participants.count { g.V().has('participant', 'ns', d.ns).has('name', it).hasNext() },
  participant_of_cps: cps().in('has_cp').hasLabel('participant').dedup().count().next(),
])
"#;

#[tokio::test]
async fn cpmem_import_of_the_study_gives_the_graph_the_data_describes() {
    let _one_at_a_time = BULK.lock().await;
    if janusgraph_store().await.is_none() {
        return;
    }
    let namespace = fresh_namespace();
    let run = || {
        std::process::Command::new(env!("CARGO_BIN_EXE_cpmem"))
            .arg("import")
            .arg(study_file())
            .env("CPMEM_STORE", "janusgraph")
            .env("CPMEM_JANUSGRAPH_URL", janusgraph_url())
            .env("CPMEM_JANUSGRAPH_NAMESPACE", &namespace)
            .env("CPMEM_LOG", "warn")
            .output()
            .expect("cpmem runs")
    };
    let first = run();
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        first.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(
        stdout.contains("imported 209 CPs (0 already present)"),
        "{stdout}"
    );
    let again = run();
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("imported 0 CPs (209 already present)")
    );

    // What the graph must hold, from the parsed study.
    let bytes = std::fs::read(study_file()).expect("the study file reads");
    let parsed = cpmem::importer::parse_study(&bytes).expect("the study parses");
    let n = parsed.patterns.len() as u64;
    let mut actions: BTreeMap<String, u64> = BTreeMap::new();
    let mut action_edges: BTreeMap<String, u64> = BTreeMap::new();
    let mut participants = BTreeSet::new();
    let mut with_participant = 0;
    for cp in &parsed.patterns {
        if let Some(p) = &cp.participant {
            participants.insert(p.as_str().to_owned());
            with_participant += 1;
        }
        for (k, step) in cp.steps.iter().enumerate() {
            for (side, action) in [("human", &step.human), ("robot", &step.robot)] {
                if action.is_some() {
                    *actions.entry(format!("{side}_action")).or_default() += 1;
                    *action_edges
                        .entry(format!("has_{side}_action_{k}"))
                        .or_default() += 1;
                }
            }
        }
    }

    let store = JanusGraphStore::open(&janusgraph_settings(&namespace))
        .await
        .expect("store opens");
    let counts: Value = store
        .call(COUNTS, json!({ "participants": participants }))
        .await
        .expect("counts");
    assert_eq!(counts["cp"], 209);
    assert_eq!(counts["cp"], n);
    assert_eq!(counts["situation"], n);
    assert_eq!(counts["actions"], json!(actions));
    assert_eq!(counts["action_edges"], json!(action_edges));
    assert!(action_edges.len() > 2, "{action_edges:?}");
    assert_eq!(
        counts["has_cp_from"],
        json!({"robot": n, "participant": with_participant})
    );
    // The listing's edges come from the same vertices.
    assert_eq!(counts["listed_from"], counts["has_cp_from"]);
    assert_eq!(counts["robot"], 1);
    assert_eq!(counts["participant"], participants.len());
    assert_eq!(counts["participant_of_cps"], participants.len());
}

#[tokio::test]
async fn migrations_run_once_and_a_broken_or_edited_step_stops_with_its_name() {
    let Some(store) = janusgraph_store().await else {
        return;
    };
    let gremlin = store.gremlin();
    let status = migrate::status(gremlin).await.unwrap();
    assert!(status.pending.is_empty(), "{status:?}");
    for (_, name, _) in migrate::STEPS {
        assert!(status.applied.contains(&(*name).to_owned()), "{name}");
    }
    // A second run is a no-op, in this process and in a new one.
    assert_eq!(
        migrate::apply_steps(gremlin, migrate::STEPS).await.unwrap(),
        0
    );
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_cpmem"))
        .arg("migrate")
        .env("CPMEM_STORE", "janusgraph")
        .env("CPMEM_JANUSGRAPH_URL", janusgraph_url())
        .env("CPMEM_LOG", "warn")
        .output()
        .expect("cpmem runs");
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("ran 0 step(s)"));

    let broken = [(
        9001,
        "9001_broken",
        "throw new IllegalStateException('broken on purpose')",
    )];
    let err = migrate::apply_steps(gremlin, &broken)
        .await
        .unwrap_err()
        .with_causes();
    assert!(
        err.contains("9001_broken") && err.contains("broken on purpose"),
        "{err}"
    );
    let status = migrate::status(gremlin).await.unwrap();
    assert!(!status.applied.contains(&"9001_broken".to_owned()));

    let edited = [(1, "0001_schema", "// someone edited an applied step")];
    let err = migrate::apply_steps(gremlin, &edited)
        .await
        .unwrap_err()
        .to_string();
    assert!(err.contains("changed after it was applied"), "{err}");
}

/// The change feed comes in pages of 1,000 live CPs; a reader sees one whole feed.
#[tokio::test]
async fn the_change_feed_pages_through_many_cps() {
    let _one_at_a_time = BULK.lock().await;
    let Some(store) = janusgraph_store().await else {
        return;
    };
    let contents = (0..2_345)
        .map(|i| {
            cpmem::domain::parse_pattern_json(json!({
                "cp_num": i,
                "name": format!("many {i}"),
                "situation": [{"object": "Large rock"}],
                "steps": [{"robot": {"action": "Wait"}}]
            }))
            .unwrap()
        })
        .collect();
    let actor = cpmem::domain::Actor::cli();
    store.import_patterns(contents, &actor).await.unwrap();
    let some = store
        .list_patterns(&Default::default(), page())
        .await
        .unwrap()
        .items;
    store.delete_pattern(some[3].id, &actor).await.unwrap();

    // The listing walks the same CPs in (created, id) order, page by page, without a sort.
    let walked: Vec<_> = support::backends::every_page(&store, &Default::default(), 100)
        .await
        .iter()
        .map(|p| (p.created_at, p.id))
        .collect();
    assert_eq!(walked.len(), 2_344);
    let mut sorted = walked.clone();
    sorted.sort();
    assert_eq!(walked, sorted);

    let all = store.changes_since(0).await.unwrap();
    assert_eq!(all.latest, 2_346, "2,345 creates and a delete");
    assert_eq!(
        all.changes.len(),
        2_345,
        "one change per CP, the deleted one as a tombstone"
    );
    let seqs: Vec<u64> = all.changes.iter().map(|c| c.seq).collect();
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order, none twice");
    assert_eq!(
        all.changes.iter().filter(|c| c.pattern.is_none()).count(),
        1
    );
    let tail = store.changes_since(1_200).await.unwrap();
    assert_eq!(tail.latest, 2_346);
    let keys = |changes: &[cpmem::store::Change]| -> Vec<(u64, uuid::Uuid)> {
        changes.iter().map(|c| (c.seq, c.id)).collect()
    };
    assert_eq!(
        keys(&tail.changes),
        keys(&all.changes[all.changes.len() - tail.changes.len()..])
    );
    assert!(tail.changes.iter().all(|c| c.seq > 1_200));
    assert!(store.changes_since(2_346).await.unwrap().changes.is_empty());
}

/// CPs stored before migration 0008 have no `listed` edges: opening their namespace adds them.
#[tokio::test]
async fn opening_a_namespace_lists_its_cps_stored_before_the_listing_edges() {
    let _one_at_a_time = BULK.lock().await;
    let Some(store) = janusgraph_store().await else {
        return;
    };
    let ids = store_small_cps(&store, "old", &[Some("anna"), Some("bert"), Some("anna")]).await;
    // As a store before 0008 left them: no edges, no mark on the counter.
    let unlisted: u64 = store
        .write(
            "d = new groovy.json.JsonSlurper().parseText(p)
             n = g.V().has('cp', 'ns', d.ns).inE('listed').count().next()
             g.V().has('cp', 'ns', d.ns).inE('listed').drop().iterate()
             g.V().has('counter', 'ns', d.ns).properties('listed_all').drop().iterate()
             groovy.json.JsonOutput.toJson(n)",
            json!({}),
        )
        .await
        .unwrap();
    assert_eq!(
        unlisted, 6,
        "a robot and a participant edge for each of 3 CPs"
    );
    assert!(
        store
            .list_patterns(&Default::default(), page())
            .await
            .unwrap()
            .items
            .is_empty()
    );

    let reopened = JanusGraphStore::open(&janusgraph_settings(store.namespace()))
        .await
        .unwrap();
    let listed: Vec<_> = reopened
        .list_patterns(&Default::default(), page())
        .await
        .unwrap()
        .items
        .into_iter()
        .map(|p| p.id)
        .collect();
    assert_eq!(listed, ids);
    // Counted in the transaction that added the last edges, which sees them.
    assert_eq!(counts_by_status(&reopened).await, [3, 3, 0, 0]);
    let anna = cpmem::store::PatternFilter {
        participant: Some("anna".into()),
        ..Default::default()
    };
    let of_anna: Vec<_> = reopened.list_patterns(&anna, page()).await.unwrap().items;
    assert_eq!(
        of_anna.iter().map(|p| p.id).collect::<Vec<_>>(),
        [ids[0], ids[2]]
    );
    // Marked done, so a third opening adds nothing: still one edge per source.
    JanusGraphStore::open(&janusgraph_settings(store.namespace()))
        .await
        .unwrap();
    let edges: u64 = store
        .call(
            "d = new groovy.json.JsonSlurper().parseText(p)
             groovy.json.JsonOutput.toJson(g.V().has('cp', 'ns', d.ns).inE('listed').count().next())",
            json!({}),
        )
        .await
        .unwrap();
    assert_eq!(edges, 6);
}

/// A namespace's counts by status live on its counter: every CP write moves them, and a
/// namespace stored before migration 0009 is counted when it is opened.
#[tokio::test]
async fn counts_are_kept_on_the_counter_and_recounted_for_an_older_namespace() {
    use cpmem::domain::Status;
    let _one_at_a_time = BULK.lock().await;
    let Some(store) = janusgraph_store().await else {
        return;
    };
    let actor = cpmem::domain::Actor::cli();
    let ids = store_small_cps(&store, "counted", &[None; 4]).await;
    store
        .set_status(ids[0], Status::Disabled, "counted", &actor)
        .await
        .unwrap();
    store
        .set_status(ids[1], Status::Pending, "counted", &actor)
        .await
        .unwrap();
    store.delete_pattern(ids[2], &actor).await.unwrap();
    let on_the_counter = || async {
        store
            .call::<Value>(
                "d = new groovy.json.JsonSlurper().parseText(p)
                 c = g.V().has('counter', 'ns', d.ns).next()
                 groovy.json.JsonOutput.toJson(['counted', 'active_cps', 'disabled_cps', 'pending_cps']
                   .collect { c.property(it).orElse(null) })",
                json!({}),
            )
            .await
            .unwrap()
    };
    assert_eq!(on_the_counter().await, json!([true, 1, 1, 1]));
    assert_eq!(counts_by_status(&store).await, [3, 1, 1, 1]);

    // As a store before 0009 left it: counts not kept (here: a wrong one, and no mark). They
    // are not used, and writes leave them, until the namespace is opened again and counted.
    let _: Value = store
        .write(
            "d = new groovy.json.JsonSlurper().parseText(p)
             c = g.V().has('counter', 'ns', d.ns).next()
             c.properties('counted').each { it.remove() }
             c.property('active_cps', 40L)
             'null'",
            json!({}),
        )
        .await
        .unwrap();
    store
        .set_status(ids[3], Status::Disabled, "uncounted", &actor)
        .await
        .unwrap();
    assert_eq!(on_the_counter().await, json!([null, 40, 1, 1]));
    assert_eq!(
        counts_by_status(&store).await,
        [3, 0, 2, 1],
        "from the edges"
    );
    let reopened = JanusGraphStore::open(&janusgraph_settings(store.namespace()))
        .await
        .unwrap();
    assert_eq!(on_the_counter().await, json!([true, 0, 2, 1]));
    assert_eq!(counts_by_status(&reopened).await, [3, 0, 2, 1]);
}

/// One small CP per entry, of that participant (or none), named `{name} {i}`.
async fn store_small_cps(
    store: &JanusGraphStore,
    name: &str,
    participants: &[Option<&str>],
) -> Vec<uuid::Uuid> {
    let mut ids = Vec::new();
    for (i, participant) in participants.iter().enumerate() {
        let content = cpmem::domain::parse_pattern_json(json!({
            "name": format!("{name} {i}"),
            "participant": participant,
            "situation": [{"object": "Large rock"}],
            "steps": [{"robot": {"action": "Wait"}}]
        }))
        .unwrap();
        let created = store
            .create_pattern(content, None, &cpmem::domain::Actor::cli())
            .await
            .unwrap();
        ids.push(created.id);
    }
    ids
}

fn page() -> cpmem::store::PageRequest {
    cpmem::store::PageRequest::first(50)
}

#[tokio::test]
async fn the_schema_refuses_what_no_migration_declared() {
    let Some(store) = janusgraph_store().await else {
        return;
    };
    let typo = r#"
d = new groovy.json.JsonSlurper().parseText(p)
graph.addVertex(T.label, 'cp', 'ns', d.ns, 'cp_nmu', 1)
'written'
"#;
    let err = store.call::<Value>(typo, json!({})).await.unwrap_err();
    assert!(
        matches!(&err, StoreError::Internal { message, .. } if message.contains("cp_nmu")),
        "{err:?}"
    );
    let label = r#"
d = new groovy.json.JsonSlurper().parseText(p)
graph.addVertex(T.label, 'cpp', 'ns', d.ns)
'written'
"#;
    assert!(store.call::<Value>(label, json!({})).await.is_err());
    assert_eq!(
        store.count_patterns(&Default::default()).await.unwrap(),
        0,
        "nothing of the refused scripts stayed"
    );
}

/// A reader takes the namespace's tombstone index range (a SERIALIZABLE range lock) and
/// lets it go after `ms` milliseconds; meanwhile a writer inserts into that range and
/// commits. Answers `"committed"` or why the commit failed.
const WRITE_BEHIND_A_READER: &str = r#"
d = new groovy.json.JsonSlurper().parseText(p)
reader = graph.newTransaction()
reader.traversal().V().has('tombstone', 'ns', d.ns).count().next()
release = Thread.start { Thread.sleep(d.ms); reader.rollback() }
writer = graph.newTransaction()
writer.addVertex(T.label, 'tombstone', 'ns', d.ns)
outcome = 'committed'
try { writer.commit() } catch (e) { root = e; while (root.cause) { root = root.cause }; outcome = root.toString().take(300) }
release.join()
groovy.json.JsonOutput.toJson(outcome)
"#;

/// A write behind a slow reader of its index range waits for it instead of failing: on a
/// loaded machine a listing can hold its range past BerkeleyJE's default lock timeout
/// (500 ms), which failed writes once cpmem's retries ran out. The server waits up to 5 s.
#[tokio::test]
async fn a_write_waits_for_a_slow_reader_of_its_range() {
    let Some(store) = janusgraph_store().await else {
        return;
    };
    let outcome: Value = store
        .call(WRITE_BEHIND_A_READER, json!({"ms": 2_000}))
        .await
        .unwrap();
    assert_eq!(outcome, json!("committed"));
}
