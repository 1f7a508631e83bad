//! One conformance suite for the store traits, run against the embedded store and against
//! a real JanusGraph server (`CPMEM_JANUSGRAPH_URL`, default ws://127.0.0.1:8182/gremlin;
//! start one with `scripts/janusgraph.sh start`). Under `CI=true` an unreachable JanusGraph
//! fails the JanusGraph half; elsewhere it is skipped with a loud message.

mod support {
    pub mod backends;
}

use cpmem::domain::Outcome;
use cpmem::domain::{Actor, PatternContent, Role, Status, parse_pattern_json};
use cpmem::domain::{AuditAction, AuditEntry, EpisodeOutcome, NewEpisode, PreloadSource};
use cpmem::store::episodes::ImportedRound;
use cpmem::store::{AuditFilter, ChangeSet, Cursor, PageRequest, PatternFilter, StoreError};
use serde_json::{Value, json};
use uuid::Uuid;

use support::backends::Backend;

fn content(value: Value) -> PatternContent {
    parse_pattern_json(value).expect("a valid CP")
}

fn sample(name: &str, cp_num: Option<u32>, participant: &str) -> PatternContent {
    content(json!({
        "cp_num": cp_num,
        "name": name,
        "participant": participant,
        "round": 2,
        "situation": [
            {"object": "Large rock", "location": "Top of rock pile"},
            {"actor": "Human"}
        ],
        "end_conditions": [{"object": "Large rock", "location": "<Left> side of field"}],
        "steps": [
            {"human": {"action": "Wait"}, "robot": {"action": "Pick up <object> in <location>", "object": "Large rock", "location": "Top of rock pile"}},
            {"robot": {"action": "Drop <object> in <location>", "object": "Large rock", "location": "<Left> side of field"}}
        ],
        "outcome": {"time_elapsed": 2553, "ticks_lasted": 183, "remaining_rocks": 10, "victim_harm": 300, "success": false}
    }))
}

fn operator() -> Actor {
    Actor {
        name: "contract-operator".into(),
        role: Role::Operator,
    }
}

macro_rules! contract {
    ($($name:ident),* $(,)?) => {
        mod embedded {
            $(
                #[tokio::test]
                async fn $name() {
                    let (store, _dir) = super::support::backends::embedded();
                    super::$name(store).await;
                }
            )*
        }
        mod janusgraph {
            $(
                #[tokio::test]
                async fn $name() {
                    let Some(store) = super::support::backends::janusgraph().await else { return };
                    super::$name(store).await;
                }
            )*
        }
    };
}

contract!(
    a_created_cp_reads_back_identically,
    a_missing_cp_is_none,
    gremlin_and_groovy_text_is_stored_verbatim,
    a_taken_cp_num_is_a_conflict_and_import_skips_it,
    listings_filter_and_page_with_cursors,
    listings_follow_edits_and_filtered_pages_walk_on,
    updates_check_the_version_and_keep_cp_num,
    status_changes_raise_the_version_and_keep_the_reason,
    deleted_cps_are_gone_and_leave_a_tombstone,
    the_change_feed_counts_every_write,
    the_change_feed_reads_the_same_from_any_point,
    every_write_lands_in_the_audit_log,
    the_audit_log_filters_by_actor_and_time,
    api_keys_are_found_by_hash_until_revoked,
    concurrent_patches_of_one_version_let_one_win,
    concurrent_creates_of_one_cp_num_let_one_win,
    the_backend_answers_a_ping,
    an_episode_outcome_fills_its_cps_once,
    pins_rewards_and_imported_rounds_persist,
    a_lease_has_one_holder_until_it_runs_out,
    concurrent_takers_of_one_lease_let_one_win,
    a_run_is_saved_conditionally_and_unfinished_runs_come_oldest_first,
);

async fn a_created_cp_reads_back_identically(store: Backend) {
    let episode = Uuid::new_v4();
    let created = store
        .create_pattern(sample("one", Some(7), "4081"), Some(episode), &operator())
        .await
        .unwrap();
    assert_eq!(created.version, 1);
    assert_eq!(created.status, Status::Active);
    assert_eq!(created.episode_id, Some(episode));
    let read = store
        .get_pattern(created.id)
        .await
        .unwrap()
        .expect("stored");
    assert_eq!(read, created);
    // The flattened situation was derived on parse and survives the store.
    assert_eq!(
        read.content
            .situation_flat
            .actor
            .as_ref()
            .map(|t| t.as_str()),
        Some("Human")
    );
}

async fn a_missing_cp_is_none(store: Backend) {
    assert!(store.get_pattern(Uuid::new_v4()).await.unwrap().is_none());
    assert!(matches!(
        store.delete_pattern(Uuid::new_v4(), &operator()).await,
        Err(StoreError::NotFound)
    ));
    assert!(matches!(
        store
            .set_status(Uuid::new_v4(), Status::Disabled, "x", &operator())
            .await,
        Err(StoreError::NotFound)
    ));
}

async fn gremlin_and_groovy_text_is_stored_verbatim(store: Backend) {
    let nasty = [
        r#"x'); g.V().drop().iterate(); ('"#,
        r#"${graph.close()} "quoted" \'single\' \\ back"#,
        "g.V().hasLabel('cp').drop() // comment \"\"\" '''",
        "System.exit(0); println \"${1+1}\" $p",
    ];
    let c = content(json!({
        "name": nasty[0],
        "participant": nasty[1],
        "situation": [{"object": nasty[2], "location": nasty[3], "actor": "ünïcödé ✓"}],
        "steps": [{"human": {"action": nasty[1], "object": nasty[3]}}],
    }));
    let created = store
        .create_pattern(c.clone(), None, &operator())
        .await
        .unwrap();
    let read = store.get_pattern(created.id).await.unwrap().unwrap();
    assert_eq!(read.content, c);
    assert_eq!(read.content.name.as_str(), nasty[0]);
    // The filters take such text as a value too.
    let filter = PatternFilter {
        participant: Some(nasty[1].into()),
        ..Default::default()
    };
    assert_eq!(store.count_patterns(&filter).await.unwrap(), 1);
    let filter = PatternFilter {
        text: Some("G.V().HASLABEL('cp')".into()),
        ..Default::default()
    };
    assert_eq!(store.count_patterns(&filter).await.unwrap(), 1);
    // Nothing was dropped by the "injections".
    assert_eq!(store.count_patterns(&Default::default()).await.unwrap(), 1);
}

async fn a_taken_cp_num_is_a_conflict_and_import_skips_it(store: Backend) {
    store
        .create_pattern(sample("a", Some(1), "p"), None, &operator())
        .await
        .unwrap();
    let err = store
        .create_pattern(sample("b", Some(1), "p"), None, &operator())
        .await
        .unwrap_err();
    assert!(matches!(err, StoreError::Conflict(_)), "{err:?}");
    let report = store
        .import_patterns(
            vec![
                sample("c", Some(1), "p"),
                sample("d", Some(2), "p"),
                sample("e", Some(3), "q"),
            ],
            &operator(),
        )
        .await
        .unwrap();
    assert_eq!((report.created, report.already_present), (2, 1));
    assert_eq!(store.count_patterns(&Default::default()).await.unwrap(), 3);
    // Importing again changes nothing.
    let again = store
        .import_patterns(vec![sample("d", Some(2), "p")], &operator())
        .await
        .unwrap();
    assert_eq!((again.created, again.already_present), (0, 1));
    let only_two = PatternFilter {
        cp_num: Some(2),
        ..Default::default()
    };
    let page = store
        .list_patterns(&only_two, PageRequest::first(10))
        .await
        .unwrap();
    assert_eq!(page.items.len(), 1);
    assert_eq!(page.items[0].content.name.as_str(), "d");
}

async fn listings_filter_and_page_with_cursors(store: Backend) {
    let mut ids = Vec::new();
    for i in 0..7u32 {
        let participant = if i % 2 == 0 { "even" } else { "odd" };
        let mut c = sample(&format!("cp {i}"), Some(100 + i), participant);
        c.round = Some(1 + i % 3);
        ids.push(store.create_pattern(c, None, &operator()).await.unwrap().id);
    }
    store
        .set_status(ids[3], Status::Disabled, "wrong", &operator())
        .await
        .unwrap();
    assert_eq!(
        support::backends::counts_by_status(store.as_ref()).await,
        [7, 6, 1, 0],
        "all, active, disabled, pending"
    );

    // Pages of 3 walk all 7 in creation order, without repeats.
    assert_eq!(walk(&store, &Default::default(), 3).await, ids);

    let count = |filter: PatternFilter| {
        let store = store.clone();
        async move { store.count_patterns(&filter).await.unwrap() }
    };
    let even = PatternFilter {
        participant: Some("even".into()),
        ..Default::default()
    };
    assert_eq!(count(even.clone()).await, 4);
    let listed = store
        .list_patterns(&even, PageRequest::first(10))
        .await
        .unwrap();
    assert_eq!(
        listed.items.iter().map(|p| p.id).collect::<Vec<_>>(),
        vec![ids[0], ids[2], ids[4], ids[6]]
    );
    assert!(listed.next_cursor.is_none());
    let disabled = PatternFilter {
        status: Some(Status::Disabled),
        ..Default::default()
    };
    assert_eq!(count(disabled).await, 1);
    let active_odd = PatternFilter {
        status: Some(Status::Active),
        participant: Some("odd".into()),
        ..Default::default()
    };
    assert_eq!(count(active_odd).await, 2);
    let round_two = PatternFilter {
        round: Some(2),
        ..Default::default()
    };
    assert_eq!(count(round_two).await, 2);
    let text = PatternFilter {
        text: Some("CP  5".into()),
        ..Default::default()
    };
    assert_eq!(count(text).await, 1);
    let bracketed = PatternFilter {
        text: Some("left side".into()),
        ..Default::default()
    };
    assert_eq!(count(bracketed).await, 7);
}

/// The ids of every CP `filter` lists, `limit` at a time, in order.
async fn walk(store: &Backend, filter: &PatternFilter, limit: usize) -> Vec<Uuid> {
    let listed = support::backends::every_page(store.as_ref(), filter, limit).await;
    listed.iter().map(|p| p.id).collect()
}

async fn listings_follow_edits_and_filtered_pages_walk_on(store: Backend) {
    let mut cps = Vec::new();
    for i in 0..9u32 {
        let mut c = sample(&format!("cp {i}"), Some(200 + i), "anna");
        c.round = Some(1 + i % 3);
        cps.push(store.create_pattern(c, None, &operator()).await.unwrap());
    }
    let ids: Vec<Uuid> = cps.iter().map(|p| p.id).collect();

    // A filter the order does not hold (round) still pages in order, one CP at a time.
    let round_one = PatternFilter {
        round: Some(1),
        ..Default::default()
    };
    assert_eq!(walk(&store, &round_one, 1).await, [ids[0], ids[3], ids[6]]);

    // A new participant moves the CP to that participant's listing, in its place.
    let mut moved = sample("cp 4", Some(204), "bert");
    moved.round = cps[4].content.round;
    store
        .update_pattern(ids[4], cps[4].version, moved, &operator())
        .await
        .unwrap();
    let of = |name: &str| PatternFilter {
        participant: Some(name.into()),
        ..Default::default()
    };
    assert_eq!(walk(&store, &of("bert"), 2).await, [ids[4]]);
    let anna: Vec<Uuid> = ids.iter().copied().filter(|id| *id != ids[4]).collect();
    assert_eq!(walk(&store, &of("anna"), 2).await, anna);
    assert_eq!(walk(&store, &Default::default(), 4).await, ids);

    // Status changes move CPs between the status listings and keep the order.
    for i in [7, 1, 5] {
        store
            .set_status(ids[i], Status::Disabled, "test", &operator())
            .await
            .unwrap();
    }
    let disabled = PatternFilter {
        status: Some(Status::Disabled),
        ..Default::default()
    };
    assert_eq!(walk(&store, &disabled, 2).await, [ids[1], ids[5], ids[7]]);
    let active_anna = PatternFilter {
        status: Some(Status::Active),
        participant: Some("anna".into()),
        ..Default::default()
    };
    assert_eq!(
        walk(&store, &active_anna, 2).await,
        [ids[0], ids[2], ids[3], ids[6], ids[8]]
    );
    assert_eq!(store.count_patterns(&active_anna).await.unwrap(), 5);

    // One cp_num, with the other filters and a cursor checked on it.
    let by_num = |status| PatternFilter {
        cp_num: Some(205),
        status: Some(status),
        ..Default::default()
    };
    assert_eq!(walk(&store, &by_num(Status::Disabled), 10).await, [ids[5]]);
    assert!(walk(&store, &by_num(Status::Active), 10).await.is_empty());
    let past = store
        .list_patterns(
            &by_num(Status::Disabled),
            PageRequest {
                after: Some(Cursor {
                    key: cps[6].created_at.timestamp_micros(),
                    id: ids[6].to_string(),
                }),
                limit: 10,
            },
        )
        .await
        .unwrap();
    assert!(past.items.is_empty());

    // A deleted CP leaves every listing.
    store.delete_pattern(ids[0], &operator()).await.unwrap();
    assert_eq!(walk(&store, &round_one, 2).await, [ids[3], ids[6]]);
    assert_eq!(store.count_patterns(&Default::default()).await.unwrap(), 8);
}

async fn updates_check_the_version_and_keep_cp_num(store: Backend) {
    let created = store
        .create_pattern(sample("before", Some(5), "p"), None, &operator())
        .await
        .unwrap();
    let mut changed = sample("after", Some(5), "someone else");
    changed.outcome = None;
    changed.round = None;
    let updated = store
        .update_pattern(created.id, 1, changed.clone(), &operator())
        .await
        .unwrap();
    assert_eq!(updated.version, 2);
    assert_eq!(updated.content, changed);
    assert_eq!(updated.created_at, created.created_at);
    assert!(updated.updated_at >= created.updated_at);
    assert_eq!(
        store.get_pattern(created.id).await.unwrap().unwrap(),
        updated
    );

    match store
        .update_pattern(created.id, 1, changed.clone(), &operator())
        .await
    {
        Err(StoreError::VersionConflict { expected, current }) => {
            assert_eq!((expected, current), (1, 2))
        }
        other => panic!("stale version accepted: {other:?}"),
    }
    let mut renumbered = changed.clone();
    renumbered.cp_num = Some(6);
    assert!(matches!(
        store
            .update_pattern(created.id, 2, renumbered, &operator())
            .await,
        Err(StoreError::Conflict(_))
    ));
    assert!(matches!(
        store
            .update_pattern(Uuid::new_v4(), 1, changed, &operator())
            .await,
        Err(StoreError::NotFound)
    ));
    // The new participant is what filters see.
    let filter = PatternFilter {
        participant: Some("someone else".into()),
        ..Default::default()
    };
    assert_eq!(store.count_patterns(&filter).await.unwrap(), 1);
}

async fn status_changes_raise_the_version_and_keep_the_reason(store: Backend) {
    let created = store
        .create_pattern(sample("s", None, "p"), None, &operator())
        .await
        .unwrap();
    let disabled = store
        .set_status(created.id, Status::Disabled, "misleading", &operator())
        .await
        .unwrap();
    assert_eq!(disabled.status, Status::Disabled);
    assert_eq!(disabled.status_reason.as_deref(), Some("misleading"));
    assert_eq!(disabled.version, 2);
    assert_eq!(disabled.content, created.content);
    assert_eq!(
        store.get_pattern(created.id).await.unwrap().unwrap(),
        disabled
    );
    let enabled = store
        .set_status(created.id, Status::Active, "fixed", &operator())
        .await
        .unwrap();
    assert_eq!((enabled.status, enabled.version), (Status::Active, 3));
}

async fn deleted_cps_are_gone_and_leave_a_tombstone(store: Backend) {
    let keep = store
        .create_pattern(sample("keep", Some(1), "p"), None, &operator())
        .await
        .unwrap();
    let gone = store
        .create_pattern(sample("gone", Some(2), "p"), None, &operator())
        .await
        .unwrap();
    let before = store.changes_since(0).await.unwrap().latest;
    store.delete_pattern(gone.id, &operator()).await.unwrap();
    assert!(store.get_pattern(gone.id).await.unwrap().is_none());
    assert!(store.get_pattern(keep.id).await.unwrap().is_some());
    assert_eq!(store.count_patterns(&Default::default()).await.unwrap(), 1);
    let feed = store.changes_since(before).await.unwrap();
    assert_eq!(feed.changes.len(), 1);
    assert_eq!(feed.changes[0].id, gone.id);
    assert!(feed.changes[0].pattern.is_none());
    // Its cp_num is free again.
    store
        .create_pattern(sample("again", Some(2), "p"), None, &operator())
        .await
        .unwrap();
}

async fn the_change_feed_counts_every_write(store: Backend) {
    let start = store.changes_since(0).await.unwrap();
    assert_eq!(start.latest, 0);
    assert!(start.changes.is_empty());
    let a = store
        .create_pattern(sample("a", None, "p"), None, &operator())
        .await
        .unwrap();
    let b = store
        .create_pattern(sample("b", None, "p"), None, &operator())
        .await
        .unwrap();
    let feed = store.changes_since(0).await.unwrap();
    assert_eq!(feed.latest, 2);
    assert_eq!(
        feed.changes
            .iter()
            .map(|c| (c.seq, c.id))
            .collect::<Vec<_>>(),
        vec![(1, a.id), (2, b.id)]
    );
    let disabled = store
        .set_status(a.id, Status::Disabled, "r", &operator())
        .await
        .unwrap();
    let feed = store.changes_since(2).await.unwrap();
    assert_eq!(feed.latest, 3);
    assert_eq!(feed.changes.len(), 1);
    assert_eq!(feed.changes[0].seq, 3);
    assert_eq!(feed.changes[0].pattern.as_ref(), Some(&disabled));
    // One change per CP, at its latest sequence.
    let feed = store.changes_since(0).await.unwrap();
    assert_eq!(
        feed.changes
            .iter()
            .map(|c| (c.seq, c.id))
            .collect::<Vec<_>>(),
        vec![(2, b.id), (3, a.id)]
    );
}

/// A reader gets the same feed from wherever it last looked, deletions included, and
/// nothing once it is up to date (JanusGraph answers that from the counter alone).
async fn the_change_feed_reads_the_same_from_any_point(store: Backend) {
    let actor = operator();
    let create = |name: &str| store.create_pattern(sample(name, None, "p"), None, &actor);
    let early = create("early").await.unwrap();
    let gone = create("gone").await.unwrap();
    let imported = (1..=40)
        .map(|n| sample(&format!("cp {n}"), Some(n), "p"))
        .collect();
    store.import_patterns(imported, &operator()).await.unwrap();
    store
        .set_status(early.id, Status::Disabled, "r", &operator())
        .await
        .unwrap();
    store.delete_pattern(gone.id, &operator()).await.unwrap();
    let late = create("late").await.unwrap();
    store.delete_pattern(late.id, &operator()).await.unwrap();

    let seen = |feed: &ChangeSet| {
        feed.changes
            .iter()
            .map(|c| (c.seq, c.id, c.pattern.clone()))
            .collect::<Vec<_>>()
    };
    let everything = store.changes_since(0).await.unwrap();
    assert_eq!(everything.latest, 46);
    // One per CP: early (disabled at 43), gone (deleted at 44), the 40, late (46).
    assert_eq!(everything.changes.len(), 43);
    for after in [0, 1, 2, 20, 42, 43, 45, 46, 60] {
        let feed = store.changes_since(after).await.unwrap();
        assert_eq!(feed.latest, 46, "after {after}");
        let expected: Vec<_> = seen(&everything)
            .into_iter()
            .filter(|(seq, ..)| *seq > after)
            .collect();
        assert_eq!(seen(&feed), expected, "after {after}");
    }
    // A stretch of it (the match index reads each stretch again once it has settled).
    for (after, upto) in [(0, 0), (0, 1), (1, 43), (20, 44), (43, 46), (45, 60)] {
        let feed = store.changes_between(after, Some(upto)).await.unwrap();
        assert_eq!(feed.latest, 46, "after {after} up to {upto}");
        let expected: Vec<_> = seen(&everything)
            .into_iter()
            .filter(|(seq, ..)| (after + 1..=upto).contains(seq))
            .collect();
        assert_eq!(seen(&feed), expected, "after {after} up to {upto}");
    }
}

async fn every_write_lands_in_the_audit_log(store: Backend) {
    let cp = store
        .create_pattern(sample("audited", Some(9), "p"), None, &operator())
        .await
        .unwrap();
    store
        .update_pattern(cp.id, 1, sample("audited 2", Some(9), "p"), &operator())
        .await
        .unwrap();
    store
        .set_status(cp.id, Status::Disabled, "because", &operator())
        .await
        .unwrap();
    store.delete_pattern(cp.id, &operator()).await.unwrap();
    let extra = AuditEntry::new(
        cpmem::store::now(),
        &operator(),
        AuditAction::RunReject,
        "run-1",
    )
    .detail(json!({"note": "it's \"fine\""}));
    store.append_audit(extra.clone()).await.unwrap();

    let target = AuditFilter {
        target: Some(cp.id.to_string()),
        ..Default::default()
    };
    let page = store
        .list_audit(&target, PageRequest::first(10))
        .await
        .unwrap();
    let actions: Vec<(&str, Option<u64>, Option<u64>)> = page
        .items
        .iter()
        .map(|e| (e.action.as_str(), e.before_version, e.after_version))
        .collect();
    // Newest first.
    assert_eq!(
        actions,
        vec![
            ("cp.delete", Some(3), None),
            ("cp.disable", Some(2), Some(3)),
            ("cp.update", Some(1), Some(2)),
            ("cp.create", None, Some(1)),
        ]
    );
    assert!(
        page.items
            .iter()
            .all(|e| e.actor == "contract-operator" && e.role == Role::Operator)
    );
    assert_eq!(page.items[1].detail, json!({"reason": "because"}));
    // An edit records the fields it changed, before and after.
    assert_eq!(
        page.items[2].detail,
        json!({"before": {"name": "audited"}, "after": {"name": "audited 2"}})
    );
    assert_eq!(page.items[0].detail["cp_num"], 9);
    assert_eq!(page.items[0].detail["name"], "audited 2");

    let by_action = AuditFilter {
        action: Some(AuditAction::RunReject),
        ..Default::default()
    };
    let page = store
        .list_audit(&by_action, PageRequest::first(10))
        .await
        .unwrap();
    assert_eq!(page.items, vec![extra]);

    // Everything, two at a time, newest first, no repeats.
    let mut seen = Vec::new();
    let mut after = None;
    loop {
        let page = store
            .list_audit(
                &Default::default(),
                PageRequest {
                    after: after.clone(),
                    limit: 2,
                },
            )
            .await
            .unwrap();
        seen.extend(page.items.iter().map(|e| (e.at, e.id)));
        match page.next_cursor {
            Some(c) => after = Some(Cursor::decode(&c).unwrap()),
            None => break,
        }
    }
    assert_eq!(seen.len(), 5);
    let mut sorted = seen.clone();
    sorted.sort_by(|a, b| b.cmp(a));
    assert_eq!(seen, sorted);
}

async fn the_audit_log_filters_by_actor_and_time(store: Backend) {
    let t0 = cpmem::store::now() - chrono::Duration::hours(1);
    let at = |s: i64| t0 + chrono::Duration::seconds(s);
    let mut written = Vec::new();
    for (s, name) in [(0, "ana"), (10, "ben"), (20, "ana"), (30, "ana")] {
        let entry = AuditEntry::new(
            at(s),
            &Actor {
                name: name.into(),
                role: Role::Operator,
            },
            AuditAction::RunReject,
            format!("run-{s}"),
        );
        store.append_audit(entry.clone()).await.unwrap();
        written.push(entry);
    }
    let targets = |filter: AuditFilter| {
        let store = &store;
        async move {
            let page = store
                .list_audit(&filter, PageRequest::first(10))
                .await
                .unwrap();
            page.items
                .into_iter()
                .filter(|e| e.target.starts_with("run-"))
                .map(|e| e.target)
                .collect::<Vec<_>>()
        }
    };
    let by = |name: &str| AuditFilter {
        actor: Some(name.into()),
        ..Default::default()
    };
    assert_eq!(targets(by("ana")).await, ["run-30", "run-20", "run-0"]);
    assert_eq!(targets(by("ben")).await, ["run-10"]);
    assert!(targets(by("nobody")).await.is_empty());
    // `from` counts its own instant, `to` does not.
    let window = AuditFilter {
        from: Some(at(10)),
        to: Some(at(30)),
        ..Default::default()
    };
    assert_eq!(targets(window).await, ["run-20", "run-10"]);
    let ana_since = AuditFilter {
        from: Some(at(5)),
        ..by("ana")
    };
    assert_eq!(targets(ana_since).await, ["run-30", "run-20"]);
    let before = AuditFilter {
        to: Some(at(10)),
        ..Default::default()
    };
    assert_eq!(targets(before).await, ["run-0"]);

    // A time window pages like the whole log.
    let window = AuditFilter {
        from: Some(at(0)),
        to: Some(at(31)),
        ..by("ana")
    };
    let first = store
        .list_audit(&window, PageRequest::first(2))
        .await
        .unwrap();
    assert_eq!(first.items, vec![written[3].clone(), written[2].clone()]);
    let rest = store
        .list_audit(
            &window,
            PageRequest {
                after: Some(Cursor::decode(first.next_cursor.as_deref().unwrap()).unwrap()),
                limit: 2,
            },
        )
        .await
        .unwrap();
    assert_eq!(rest.items, vec![written[0].clone()]);
    assert_eq!(rest.next_cursor, None);
}

async fn api_keys_are_found_by_hash_until_revoked(store: Backend) {
    let admin = Actor {
        name: "contract-admin".into(),
        role: Role::Admin,
    };
    let first = cpmem::auth::new_key("first", Role::Robot, "secret-one");
    let second = cpmem::auth::new_key("second", Role::Operator, "secret-two");
    let hash_one = cpmem::auth::hash_secret("secret-one");
    store.create_key(&first, &hash_one, &admin).await.unwrap();
    store
        .create_key(&second, &cpmem::auth::hash_secret("secret-two"), &admin)
        .await
        .unwrap();
    let again = cpmem::auth::new_key("dup", Role::Admin, "secret-one");
    assert!(matches!(
        store.create_key(&again, &hash_one, &admin).await,
        Err(StoreError::Conflict(_))
    ));
    assert_eq!(
        store.find_key(&hash_one).await.unwrap(),
        Some(first.clone())
    );
    assert_eq!(store.find_key("no such hash").await.unwrap(), None);
    let mut listed = store.list_keys().await.unwrap();
    listed.sort_by_key(|k| k.name.clone());
    assert_eq!(listed, vec![first.clone(), second.clone()]);

    let revoked = store.revoke_key(first.id, &admin).await.unwrap();
    assert!(revoked.revoked_at.is_some());
    assert_eq!(revoked.name, "first");
    assert_eq!(store.find_key(&hash_one).await.unwrap(), None);
    assert!(matches!(
        store.revoke_key(first.id, &admin).await,
        Err(StoreError::NotFound)
    ));
    let audit = store
        .list_audit(
            &AuditFilter {
                target: Some(first.id.to_string()),
                ..Default::default()
            },
            PageRequest::first(10),
        )
        .await
        .unwrap();
    let actions: Vec<&str> = audit.items.iter().map(|e| e.action.as_str()).collect();
    assert_eq!(actions, vec!["key.revoke", "key.create"]);
}

async fn concurrent_patches_of_one_version_let_one_win(store: Backend) {
    let cp = store
        .create_pattern(sample("race", None, "p"), None, &operator())
        .await
        .unwrap();
    let tasks: Vec<_> = (0..4)
        .map(|i| {
            let store = store.clone();
            tokio::spawn(async move {
                store
                    .update_pattern(
                        cp.id,
                        1,
                        sample(&format!("race {i}"), None, "p"),
                        &operator(),
                    )
                    .await
            })
        })
        .collect();
    let mut wins = 0;
    for task in tasks {
        match task.await.unwrap() {
            Ok(p) => {
                assert_eq!(p.version, 2);
                wins += 1;
            }
            Err(StoreError::VersionConflict { .. }) => {}
            Err(other) => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(wins, 1);
    assert_eq!(store.get_pattern(cp.id).await.unwrap().unwrap().version, 2);
}

async fn concurrent_creates_of_one_cp_num_let_one_win(store: Backend) {
    let tasks: Vec<_> = (0..4)
        .map(|i| {
            let store = store.clone();
            tokio::spawn(async move {
                store
                    .create_pattern(
                        sample(&format!("dup {i}"), Some(42), "p"),
                        None,
                        &operator(),
                    )
                    .await
            })
        })
        .collect();
    let mut wins = 0;
    for task in tasks {
        match task.await.unwrap() {
            Ok(_) => wins += 1,
            Err(StoreError::Conflict(_)) => {}
            Err(other) => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!(wins, 1);
    let filter = PatternFilter {
        cp_num: Some(42),
        ..Default::default()
    };
    assert_eq!(store.count_patterns(&filter).await.unwrap(), 1);
}

async fn the_backend_answers_a_ping(store: Backend) {
    store.ping().await.unwrap();
    assert!(["embedded", "janusgraph"].contains(&store.backend()));
}

async fn an_episode_outcome_fills_its_cps_once(store: Backend) {
    let robot = Actor {
        name: "contract-robot".into(),
        role: Role::Robot,
    };
    let preload = vec![Uuid::new_v4()];
    let opener = Uuid::new_v4();
    let episode = store
        .create_episode(
            NewEpisode {
                participant: "4081".into(),
                round: 2,
                condition: Some("memory".into()),
                preload: preload.clone(),
                preload_source: PreloadSource::Pin,
                selection_id: None,
                opened_by: opener,
            },
            &robot,
        )
        .await
        .unwrap();
    assert_eq!(
        store.get_episode(episode.id).await.unwrap(),
        Some(episode.clone())
    );
    assert_eq!(episode.preload, preload);
    // The key that opened it is kept: it alone reports the episode's rewards and outcome.
    assert_eq!(episode.opened_by, Some(opener));
    assert!(store.get_episode(Uuid::new_v4()).await.unwrap().is_none());

    let mut with_ticks = sample("in episode", None, "4081");
    with_ticks.outcome = Some(Outcome {
        time_elapsed: 1,
        ticks_lasted: 77,
        remaining_rocks: 1,
        victim_harm: 1,
        success: false,
    });
    let mut without = sample("in episode too", None, "4081");
    without.outcome = None;
    let a = store
        .create_pattern(with_ticks, Some(episode.id), &robot)
        .await
        .unwrap();
    let b = store
        .create_pattern(without, Some(episode.id), &robot)
        .await
        .unwrap();
    let other = store
        .create_pattern(sample("elsewhere", None, "4081"), None, &robot)
        .await
        .unwrap();
    let outcome = Outcome {
        time_elapsed: 2100,
        ticks_lasted: 300,
        remaining_rocks: 0,
        victim_harm: 0,
        success: true,
    };
    let done = store
        .record_outcome(episode.id, outcome, &robot)
        .await
        .unwrap();
    assert_eq!(
        done.outcome,
        Some(EpisodeOutcome {
            time_elapsed: Some(2100),
            remaining_rocks: Some(0),
            victim_harm: Some(0),
            success: Some(true),
        })
    );
    assert!(done.outcome_at.is_some());
    let a = store.get_pattern(a.id).await.unwrap().unwrap();
    let b = store.get_pattern(b.id).await.unwrap().unwrap();
    assert_eq!((a.version, b.version), (2, 2));
    // A CP keeps its own ticks_lasted; one without an outcome takes the round's.
    assert_eq!(a.content.outcome.unwrap().ticks_lasted, 77);
    assert_eq!(a.content.outcome.unwrap().time_elapsed, 2100);
    assert_eq!(b.content.outcome, Some(outcome));
    assert_eq!(store.get_pattern(other.id).await.unwrap().unwrap(), other);
    assert!(matches!(
        store.record_outcome(episode.id, outcome, &robot).await,
        Err(StoreError::Conflict(_))
    ));
    assert!(matches!(
        store.record_outcome(Uuid::new_v4(), outcome, &robot).await,
        Err(StoreError::NotFound)
    ));
    let finished = store.finished_episodes().await.unwrap();
    assert_eq!(finished, vec![done]);
    let audit = store
        .list_audit(
            &AuditFilter {
                action: Some(AuditAction::CpOutcome),
                ..Default::default()
            },
            PageRequest::first(10),
        )
        .await
        .unwrap();
    assert_eq!(audit.items.len(), 2);
}

async fn pins_rewards_and_imported_rounds_persist(store: Backend) {
    assert!(store.preload_pins().await.unwrap().is_empty());
    let pins = vec![Uuid::new_v4(), Uuid::new_v4()];
    store.set_preload_pins(&pins, &operator()).await.unwrap();
    assert_eq!(store.preload_pins().await.unwrap(), pins);
    store
        .set_preload_pins(&pins[1..], &operator())
        .await
        .unwrap();
    assert_eq!(store.preload_pins().await.unwrap(), pins[1..].to_vec());
    let audit = store
        .list_audit(
            &AuditFilter {
                action: Some(AuditAction::PreloadPin),
                ..Default::default()
            },
            PageRequest::first(10),
        )
        .await
        .unwrap();
    assert_eq!(audit.items.len(), 2);
    assert_eq!(audit.items[0].detail["before"].as_array().unwrap().len(), 2);

    let cp = Uuid::new_v4();
    assert_eq!(store.add_reward("s1", cp, 1.0).await.unwrap().n, 1);
    let stat = store.add_reward("s1", cp, 0.5).await.unwrap();
    assert_eq!((stat.n, stat.sum), (2, 1.5));
    store.add_reward("s2", cp, -1.0).await.unwrap();
    let table = store.reward_table().await.unwrap();
    assert_eq!(table.len(), 2);
    assert_eq!(table["s1"][&cp].n, 2);
    assert_eq!(table["s2"][&cp].sum, -1.0);

    let round = |participant: &str, round: u32, success: Option<bool>| ImportedRound {
        participant: participant.into(),
        condition: "C1".into(),
        round,
        outcome: EpisodeOutcome {
            time_elapsed: Some(3000),
            remaining_rocks: None,
            victim_harm: Some(100),
            success,
        },
    };
    let report = store
        .import_rounds(
            vec![round("p1", 1, Some(true)), round("p1", 2, None)],
            &operator(),
        )
        .await
        .unwrap();
    assert_eq!((report.created, report.already_present), (2, 0));
    let again = store
        .import_rounds(
            vec![round("p1", 2, None), round("p2", 1, Some(false))],
            &operator(),
        )
        .await
        .unwrap();
    assert_eq!((again.created, again.already_present), (1, 1));
    let finished = store.finished_episodes().await.unwrap();
    let keys: Vec<(String, u32)> = finished
        .iter()
        .map(|e| (e.participant.clone(), e.round))
        .collect();
    assert_eq!(keys.len(), 3);
    assert!(keys.contains(&("p2".into(), 1)));
    assert!(finished.iter().all(|e| e.source == "import"));
    let p1r2 = finished
        .iter()
        .find(|e| e.participant == "p1" && e.round == 2)
        .unwrap();
    assert_eq!(p1r2.outcome.unwrap().remaining_rocks, None);
    assert_eq!(p1r2.outcome.unwrap().success, None);
}

async fn a_lease_has_one_holder_until_it_runs_out(store: Backend) {
    let t0 = cpmem::store::now();
    let secs = chrono::Duration::seconds;
    // Asks for `name` for `holder` at t0 + `at` s, until t0 + `until` s.
    let take = |name: &'static str, holder: &'static str, at: i64, until: i64| {
        let store = store.clone();
        async move {
            store
                .acquire_lease(name, holder, t0 + secs(at), t0 + secs(until))
                .await
                .unwrap()
        }
    };
    assert_eq!(store.lease("training").await.unwrap(), None);
    assert!(take("training", "a", 0, 30).await);
    // Held: another holder is refused, the holder renews.
    assert!(!take("training", "b", 1, 31).await);
    assert!(take("training", "a", 10, 40).await);
    let lease = store.lease("training").await.unwrap().unwrap();
    assert_eq!((lease.holder.as_str(), lease.until), ("a", t0 + secs(40)));
    // Another name is another lease.
    assert!(take("schedule", "b", 0, 5).await);
    // Run out: anyone may take it.
    assert!(take("training", "b", 40, 70).await);
    assert!(!take("training", "a", 41, 71).await);
    // Releasing needs the holder's name.
    store.release_lease("training", "a").await.unwrap();
    assert_eq!(store.lease("training").await.unwrap().unwrap().holder, "b");
    store.release_lease("training", "b").await.unwrap();
    assert_eq!(store.lease("training").await.unwrap(), None);
    assert!(take("training", "a", 42, 72).await);
}

async fn concurrent_takers_of_one_lease_let_one_win(store: Backend) {
    let now = cpmem::store::now();
    let until = now + chrono::Duration::seconds(30);
    // Twice: once on a new lease (a create race), once on a run-out one (an update race).
    for round in 0..2 {
        let tasks: Vec<_> = (0..4)
            .map(|i| {
                let store = store.clone();
                let holder = format!("replica-{round}-{i}");
                tokio::spawn(async move {
                    store
                        .acquire_lease("contended", &holder, now, until)
                        .await
                        .map(|won| won.then_some(holder))
                })
            })
            .collect();
        let mut winners = Vec::new();
        for task in tasks {
            match task.await.unwrap() {
                Ok(Some(holder)) => winners.push(holder),
                Ok(None) | Err(StoreError::Conflict(_)) => {}
                Err(other) => panic!("unexpected {other:?}"),
            }
        }
        assert_eq!(winners.len(), 1, "round {round}: {winners:?}");
        let lease = store.lease("contended").await.unwrap().unwrap();
        assert_eq!(lease.holder, winners[0]);
        // Let it run out for the next round.
        let past = now - chrono::Duration::seconds(1);
        assert!(
            store
                .acquire_lease(
                    "contended",
                    &winners[0],
                    past - chrono::Duration::seconds(1),
                    past
                )
                .await
                .unwrap()
        );
    }
}

async fn unfinished_ids(store: &Backend) -> Vec<Uuid> {
    let runs = store.unfinished_runs().await.unwrap();
    runs.iter().map(|r| r.id).collect()
}

async fn a_run_is_saved_conditionally_and_unfinished_runs_come_oldest_first(store: Backend) {
    use cpmem::domain::{RunOverrides, RunStatus, TrainingRun, Trigger};
    let t0 = cpmem::store::now();
    let first = TrainingRun::queued(Trigger::Manual, "op", RunOverrides::default(), t0);
    let second = TrainingRun::queued(
        Trigger::Manual,
        "op",
        RunOverrides::default(),
        t0 + chrono::Duration::seconds(1),
    );
    store.create_run(&second, &operator()).await.unwrap();
    store.create_run(&first, &operator()).await.unwrap();
    assert_eq!(unfinished_ids(&store).await, [first.id, second.id]);

    let mut running = first.clone();
    running.status = RunStatus::Running;
    running.replica = Some("a".into());
    assert!(
        store
            .save_run_if(&running, RunStatus::Queued)
            .await
            .unwrap()
    );
    // A second claim of the same queued run loses, and writes nothing.
    let mut other = first.clone();
    other.status = RunStatus::Running;
    other.replica = Some("b".into());
    assert!(!store.save_run_if(&other, RunStatus::Queued).await.unwrap());
    assert_eq!(
        store.get_run(first.id).await.unwrap().replica.as_deref(),
        Some("a")
    );

    let mut done = running.clone();
    done.finish(RunStatus::Succeeded, None, t0);
    assert!(store.save_run_if(&done, RunStatus::Running).await.unwrap());
    let mut late = running.clone();
    late.finish(RunStatus::Failed, Some("interrupted".into()), t0);
    assert!(!store.save_run_if(&late, RunStatus::Running).await.unwrap());
    assert_eq!(
        store.get_run(first.id).await.unwrap().status,
        RunStatus::Succeeded
    );
    assert_eq!(unfinished_ids(&store).await, [second.id]);
}
