//! What the MATRX robot needs of a tick (issue "Serve the real MATRX robot"): the
//! condition rule for boxes with an actor, the study's stop rule, the team's memory
//! and where each match comes from, read-your-writes, compact answers, unknown terms,
//! CPs named by id, cp_num or name, robots reading CPs, and the editor's message.

use cpmem::domain::{Actor, Condition, Role, Text, parse_pattern_json};
use reqwest::Method;
use serde_json::{Value, json};

use crate::helpers::{TestApp, error_of, spawn_app};

fn condition(object: Option<&str>, location: &str, actor: Option<&str>) -> Value {
    let mut c = json!({"location": location});
    if let Some(o) = object {
        c["object"] = json!(o);
    }
    if let Some(a) = actor {
        c["actor"] = json!(a);
    }
    c
}

/// A CP of `participant` that holds when a large rock is at `location`.
fn cp_at(name: &str, participant: &str, location: &str) -> Value {
    json!({
        "name": name,
        "participant": participant,
        "situation": [{"object": "Large rock", "location": location}],
        "steps": [{"robot": {"action": "Pick up <object> in <location>", "object": "Large rock", "location": location}}],
    })
}

async fn open(app: &TestApp, participant: &str) -> String {
    let response = app
        .post_json(
            "/v1/episodes",
            Role::Robot,
            &json!({"participant": participant, "round": 1}),
        )
        .await;
    assert_eq!(response.status(), 201);
    let body: Value = response.json().await.unwrap();
    body["id"].as_str().unwrap().to_owned()
}

async fn tick(app: &TestApp, episode: &str, body: Value) -> Value {
    let response = app
        .post_json(&format!("/v1/episodes/{episode}/match"), Role::Robot, &body)
        .await;
    let status = response.status();
    let text = response.text().await.unwrap();
    assert_eq!(status, 200, "{text}");
    serde_json::from_str(&text).unwrap()
}

fn names(answer: &Value) -> Vec<&str> {
    answer["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect()
}

async fn cp_by_num(app: &TestApp, num: u32) -> Value {
    let page: Value = app
        .get_json(&format!("/v1/cps?cp_num={num}"), Role::Operator)
        .await;
    page["items"][0].clone()
}

#[tokio::test]
async fn a_box_with_an_object_and_an_actor_holds_when_each_is_there() {
    let app = spawn_app().await;
    app.import_study().await;
    for num in 113..=117 {
        let cp = cp_by_num(&app, num).await;
        let situation = cp["situation"].as_array().unwrap();
        assert!(
            situation
                .iter()
                .all(|c| c.get("object").is_none() || c.get("actor").is_none()),
            "CP {num}: no condition names both an object and an actor: {situation:?}"
        );
        assert!(
            situation.contains(&condition(None, "Top of rock pile", Some("Robot"))),
            "CP {num}: the robot is a subject of its own: {situation:?}"
        );
        // The facts a robot sends: the rock where it lies, the robot where it stands.
        let answer: Value = app
            .post_json(
                "/v1/match",
                Role::Robot,
                &json!({"facts": situation, "limit": 100000}),
            )
            .await
            .json()
            .await
            .unwrap();
        let id = cp["id"].as_str().unwrap();
        assert!(
            answer["matches"]
                .as_array()
                .unwrap()
                .iter()
                .any(|m| m["id"] == id),
            "CP {num} holds"
        );
    }
}

#[tokio::test]
async fn a_cp_stored_under_the_old_rule_is_read_and_matched_under_the_new_one() {
    let app = spawn_app().await;
    // As an earlier version stored it: one condition with both an object and an actor.
    let mut content = parse_pattern_json(cp_at("Old box", "7", "Top of rock pile")).unwrap();
    let t = |s: &str| Some(Text::parse(s, "t").unwrap());
    content.situation = vec![Condition {
        object: t("Large rock"),
        location: t("Top of rock pile"),
        actor: t("Robot"),
    }];
    let stored = app
        .store
        .create_pattern(content, None, &Actor::cli())
        .await
        .unwrap();
    let read: Value = app
        .get_json(&format!("/v1/cps/{}", stored.id), Role::Operator)
        .await;
    assert_eq!(
        read["situation"],
        json!([
            condition(Some("Large rock"), "Top of rock pile", None),
            condition(None, "Top of rock pile", Some("Robot")),
        ])
    );
    let episode = open(&app, "7").await;
    let facts = json!([
        {"object": "Large rock", "location": "Top of rock pile"},
        {"actor": "Robot", "location": "Top of rock pile"},
    ]);
    // The index is fed by the poller here (the write bypassed the API).
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
    loop {
        let answer = tick(&app, &episode, json!({"facts": facts})).await;
        if names(&answer) == ["Old box"] {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "never matched: {answer}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

#[tokio::test]
async fn a_running_cp_stops_by_the_studys_rule_and_says_why() {
    let app = spawn_app().await;
    let mut body = cp_at("Clear the top", "4081", "Top of rock pile");
    body["end_conditions"] = json!([{"object": "Large rock", "location": "<Right> side of field"}]);
    let cp = app.create_cp(&body).await;
    let id = cp["id"].as_str().unwrap().to_owned();
    let episode = open(&app, "4081").await;
    let on_top = json!({"object": "Large rock", "location": "Top of rock pile"});
    let at_right = json!({"object": "Large rock", "location": "Right side of field"});
    let decide = |facts: Value| {
        let app = &app;
        let episode = &episode;
        let id = id.clone();
        async move { tick(app, episode, json!({"facts": facts, "executing_cp": id})).await }
    };

    let answer = decide(json!([on_top])).await;
    assert_eq!(answer["decision"], "continue");
    assert!(answer.get("stop_reason").is_none());

    let answer = decide(json!([on_top, at_right])).await;
    assert_eq!(answer["decision"], "stop");
    assert_eq!(answer["stop_reason"], "end_conditions_hold");

    let answer = decide(json!([{"object": "Large rock", "location": "Bottom of rock pile"}])).await;
    assert_eq!(answer["decision"], "stop");
    assert_eq!(answer["stop_reason"], "start_conditions_no_longer_hold");

    let response = app
        .post_json(
            &format!("/v1/cps/{id}/disable"),
            Role::Operator,
            &json!({"reason": "wrong rock"}),
        )
        .await;
    assert_eq!(response.status(), 200);
    let answer = decide(json!([on_top])).await;
    assert_eq!(answer["stop_reason"], "disabled");

    let response = app
        .request(Method::DELETE, &format!("/v1/cps/{id}"), Some(Role::Admin))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 204);
    let answer = decide(json!([on_top])).await;
    assert_eq!(answer["decision"], "stop");
    assert_eq!(answer["stop_reason"], "deleted");
    // The robot may know it by name only: a deleted CP is still told apart.
    let answer = tick(
        &app,
        &episode,
        json!({"facts": [on_top], "executing_cp": "Clear the top"}),
    )
    .await;
    assert_eq!(answer["stop_reason"], "deleted");
}

#[tokio::test]
async fn the_memory_scope_is_the_preload_and_the_teams_own_cps() {
    let app = spawn_app().await;
    let pinned = app
        .create_cp(&cp_at("Pinned", "1", "Top of rock pile"))
        .await;
    app.create_cp(&cp_at("Own", "4081", "Top of rock pile"))
        .await;
    app.create_cp(&cp_at("Other team", "2", "Top of rock pile"))
        .await;
    let response = app
        .request(Method::PUT, "/v1/preload", Some(Role::Operator))
        .json(&json!({"cps": [pinned["id"]]}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    let episode = open(&app, "4081").await;
    let facts = json!([{"object": "Large rock", "location": "Top of rock pile"}]);

    let memory = tick(&app, &episode, json!({"facts": facts})).await;
    assert_eq!(memory["scope"], "memory");
    assert_eq!(names(&memory), ["Pinned", "Own"]);
    let sources: Vec<&Value> = memory["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| &m["source"])
        .collect();
    assert_eq!(sources, [&json!("preload"), &json!("own")]);

    let all = tick(&app, &episode, json!({"facts": facts, "scope": "all"})).await;
    assert_eq!(names(&all), ["Pinned", "Own", "Other team"]);
    assert_eq!(all["matches"][2]["source"], "other");
    assert_eq!(all["total"], 3);

    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/match"),
            Role::Robot,
            &json!({"facts": facts, "scope": "everything"}),
        )
        .await;
    let (status, _, field) = error_of(response).await;
    assert_eq!((status, field.as_deref()), (422, Some("scope")));
}

#[tokio::test]
async fn a_cp_written_in_an_episode_matches_on_the_writers_very_next_request() {
    let app = spawn_app().await;
    let episode = open(&app, "4081").await;
    let facts = json!([{"object": "Small rock", "location": "Above rock pile"}]);
    for round in 0..5 {
        let mut body = cp_at(&format!("Fresh {round}"), "ignored", "Above rock pile");
        body["situation"] = json!([{"object": "Small rock", "location": "Above rock pile"}]);
        let response = app
            .post_json(&format!("/v1/episodes/{episode}/cps"), Role::Robot, &body)
            .await;
        assert_eq!(response.status(), 201);
        // No waiting: the next request already sees it, as the team's own.
        let answer = tick(&app, &episode, json!({"facts": facts})).await;
        assert_eq!(answer["total"], round + 1, "{answer}");
        assert!(
            answer["matches"]
                .as_array()
                .unwrap()
                .iter()
                .all(|m| m["source"] == "own")
        );
    }
    // Through /v1/cps as well (a robot storing a CP for its team outside the episode).
    app.create_cp(&cp_at("Direct", "4081", "Above rock pile"))
        .await;
    let answer = tick(
        &app,
        &episode,
        json!({"facts": [{"object": "Large rock", "location": "Above rock pile"}]}),
    )
    .await;
    assert_eq!(names(&answer), ["Direct"]);
}

#[tokio::test]
async fn answers_are_compact_unless_the_body_is_asked_for() {
    let app = spawn_app().await;
    let mut body = cp_at("Clear the top", "4081", "Top of rock pile");
    body["cp_num"] = json!(901);
    let cp = app.create_cp(&body).await;
    let episode = open(&app, "4081").await;
    let facts = json!([{"object": "Large rock", "location": "Top of rock pile"}]);

    let compact = tick(&app, &episode, json!({"facts": facts})).await;
    let item = compact["matches"][0].as_object().unwrap();
    let mut keys: Vec<&str> = item.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "cp_num",
            "end_conditions_hold",
            "id",
            "name",
            "score",
            "source"
        ]
    );
    assert_eq!(item["id"], cp["id"]);
    assert_eq!(item["cp_num"], 901);
    assert_eq!(item["name"], "Clear the top");

    let full = tick(&app, &episode, json!({"facts": facts, "include": ["cp"]})).await;
    assert_eq!(full["matches"][0]["cp"], cp);
    let explained = tick(&app, &episode, json!({"facts": facts, "explain": true})).await;
    assert_eq!(explained["matches"][0]["conditions"][0]["fact"], 0);
    assert!(explained["matches"][0].get("cp").is_none());

    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/match"),
            Role::Robot,
            &json!({"facts": facts, "include": ["steps"]}),
        )
        .await;
    let (status, _, field) = error_of(response).await;
    assert_eq!((status, field.as_deref()), (422, Some("include[0]")));
}

#[tokio::test]
async fn terms_no_cp_uses_are_listed_as_unknown() {
    let app = spawn_app().await;
    app.create_cp(&cp_at("Clear the top", "4081", "Top of rock pile"))
        .await;
    // MATRX object ids instead of the study's words match nothing, and say so.
    let answer: Value = app
        .post_json(
            "/v1/match",
            Role::Robot,
            &json!({"facts": [
                {"object": "large1", "location": "Top of rock pile"},
                {"object": "Large rock", "location": "top of ROCK pile"},
                {"actor": "Large rock"},
                {"object": "brownlong1", "location": ["Top of rock pile", "Rock pile"]},
            ]}),
        )
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(
        answer["unknown"],
        json!([
            {"key": "object", "value": "large1"},
            {"key": "actor", "value": "large rock"},
            {"key": "object", "value": "brownlong1"},
            {"key": "location", "value": "rock pile"},
        ])
    );
    assert_eq!(answer["total"], 1);
}

#[tokio::test]
async fn robots_read_the_cps_they_can_match() {
    let app = spawn_app().await;
    let cp = app
        .create_cp(&cp_at("Readable", "4081", "Top of rock pile"))
        .await;
    let path = format!("/v1/cps/{}", cp["id"].as_str().unwrap());
    let response = app.get(&path, Role::Robot).await;
    assert_eq!(response.status(), 200);
    assert!(response.headers().get("etag").is_some());
    assert_eq!(response.json::<Value>().await.unwrap(), cp);
    let response = app
        .post_json(
            &format!("{path}/disable"),
            Role::Operator,
            &json!({"reason": "review"}),
        )
        .await;
    assert_eq!(response.status(), 200);
    let (status, code, _) = error_of(app.get(&path, Role::Robot).await).await;
    assert_eq!((status, code.as_str()), (404, "not_found"));
    assert_eq!(app.get(&path, Role::Operator).await.status(), 200);
    // Robots still may not list or edit.
    assert_eq!(app.get("/v1/cps", Role::Robot).await.status(), 403);
}

#[tokio::test]
async fn cps_are_named_by_id_cp_num_or_name() {
    let app = spawn_app().await;
    let mut body = cp_at("Clear the top", "4081", "Top of rock pile");
    body["cp_num"] = json!(902);
    let cp = app.create_cp(&body).await;
    app.create_cp(&cp_at("Someone else's", "9", "Top of rock pile"))
        .await;
    let episode = open(&app, "4081").await;
    let facts = json!([{"object": "Large rock", "location": "Top of rock pile"}]);
    let state =
        json!({"progress_quartile": 1, "contributed_more": "human", "human_standing_still": false});
    for name in [cp["id"].clone(), json!(902), json!("clear the TOP")] {
        let answer = tick(
            &app,
            &episode,
            json!({"facts": facts, "executing_cp": name}),
        )
        .await;
        assert_eq!(answer["decision"], "continue", "executing_cp {name}");
        let response = app
            .post_json(
                &format!("/v1/episodes/{episode}/reward"),
                Role::Robot,
                &json!({"cp": name, "state": state, "reward": 1.0}),
            )
            .await;
        assert_eq!(response.status(), 200, "reward for {name}");
        let stats: Value = response.json().await.unwrap();
        assert_eq!(stats["cp"], cp["id"]);
    }
    // Three rewards landed on the one CP.
    let answer = tick(&app, &episode, json!({"facts": facts, "state": state})).await;
    assert_eq!(answer["decision_scores"][0]["n"], 3);

    // A name outside the episode's memory, an unknown cp_num, a wrong type: 422 naming it.
    for (bad, field) in [
        (json!("Someone else's"), "executing_cp"),
        (json!(77777), "executing_cp"),
        (json!(true), "executing_cp"),
    ] {
        let response = app
            .post_json(
                &format!("/v1/episodes/{episode}/match"),
                Role::Robot,
                &json!({"facts": facts, "executing_cp": bad}),
            )
            .await;
        let (status, _, got) = error_of(response).await;
        assert_eq!((status, got.as_deref()), (422, Some(field)), "{bad}");
    }
    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/reward"),
            Role::Robot,
            &json!({"cp": "No such CP", "state": state, "reward": 1.0}),
        )
        .await;
    let (status, _, field) = error_of(response).await;
    assert_eq!((status, field.as_deref()), (422, Some("cp")));
}

/// One box of the editor: its dropped items' HTML, as the GUI sends it.
fn editor_box(items: &[(&str, &str)]) -> String {
    items
        .iter()
        .map(|(kind, inner)| {
            format!("<div class=\"item {kind}\" clonable=\"false\">\n  {inner}\n</div>")
        })
        .collect()
}

fn editor_message() -> Value {
    let task = |verb: &str| {
        format!(
            r#"<p>{verb} </p><div class="invulvakje"><i>object</i></div><p> in </p><div class="invulvakje inv_loc"><i>location</i></div>"#
        )
    };
    let right = r#"<button class="leftrightbutton" id="leftrightbutton2"><i>Right</i></button><p> side of field</p>"#;
    json!({
        "name": "Rock to the right",
        "situation": [
            editor_box(&[("object_cp", "<p>Large rock</p>"), ("actor", "<p>Robot</p>"), ("location", "<p>Top of rock pile</p>")]),
            "",
        ],
        "actionA": ["", "", ""],
        "actionB": [
            editor_box(&[("task", &task("Pick up")), ("object_cp", "<p>Large rock</p>"), ("location", "<p>Top of rock pile</p>")]),
            editor_box(&[("task", &task("Drop")), ("object_cp", "<p>Large rock</p>"), ("location", right)]),
            "",
        ],
        "postsitu": [editor_box(&[("object_cp", "<p>Large rock</p>"), ("location", right)]), ""],
        "html_content": "{\"situation\": \"…\"}",
    })
}

#[tokio::test]
async fn the_editors_message_becomes_a_cp_with_its_end_situation() {
    let app = spawn_app().await;
    let episode = open(&app, "4081").await;
    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/cps"),
            Role::Robot,
            &editor_message(),
        )
        .await;
    let text = response.status();
    let cp: Value = response.json().await.unwrap();
    assert_eq!(text, 201, "{cp}");
    assert_eq!(cp["name"], "Rock to the right");
    assert_eq!(cp["participant"], "4081");
    assert_eq!(
        cp["situation"],
        json!([
            condition(Some("Large rock"), "Top of rock pile", None),
            condition(None, "Top of rock pile", Some("Robot")),
        ])
    );
    assert_eq!(
        cp["end_conditions"],
        json!([condition(Some("Large rock"), "<Right> side of field", None)])
    );
    assert_eq!(cp["steps"].as_array().unwrap().len(), 2);
    assert_eq!(
        cp["steps"][1]["robot"],
        json!({"action": "Drop <object> in <location>", "object": "Large rock", "location": "<Right> side of field"})
    );
    assert_eq!(cp["steps"][0]["human"], Value::Null);

    // It runs and stops when its end situation holds.
    let facts = json!([
        {"object": "Large rock", "location": "Top of rock pile"},
        {"actor": "Robot", "location": "Top of rock pile"},
        {"object": "Large rock", "location": "Right side of field"},
    ]);
    let answer = tick(
        &app,
        &episode,
        json!({"facts": facts, "executing_cp": "Rock to the right"}),
    )
    .await;
    assert_eq!(answer["stop_reason"], "end_conditions_hold");
}

#[tokio::test]
async fn a_malformed_editor_message_names_the_part_and_stores_nothing() {
    let app = spawn_app().await;
    let episode = open(&app, "4081").await;
    let mut unknown_kind = editor_message();
    unknown_kind["postsitu"][0] = json!(editor_box(&[("colour", "<p>red</p>")]));
    let mut not_items = editor_message();
    not_items["actionB"][1] = json!("Drop the rock on the right");
    let mut not_a_list = editor_message();
    not_a_list["situation"] = json!("Large rock");
    let mut no_situation = editor_message();
    no_situation["situation"] = json!(["", ""]);
    let mut uneven = editor_message();
    uneven["actionA"] = json!([""]);
    let mut extra = editor_message();
    extra["colour"] = json!("red");
    for (body, part) in [
        (unknown_kind, "postsitu[0].items[0]"),
        (not_items, "actionB[1]"),
        (not_a_list, "situation"),
        (no_situation, "situation"),
        (uneven, "actionA"),
        (extra, "colour"),
    ] {
        for path in [format!("/v1/episodes/{episode}/cps"), "/v1/cps".to_owned()] {
            let response = app.post_json(&path, Role::Robot, &body).await;
            let (status, _, field) = error_of(response).await;
            assert_eq!((status, field.as_deref()), (422, Some(part)), "{path}");
        }
    }
    assert_eq!(app.cp_count().await, 0, "nothing was stored");
}

#[tokio::test]
async fn only_the_key_that_opened_an_episode_reports_its_rewards_and_outcome() {
    let app = spawn_app().await;
    app.create_cp(&cp_at("Clear the top", "4081", "Top of rock pile"))
        .await;
    let episode = open(&app, "4081").await;
    let (_, other_robot) = cpmem::auth::create_key(
        app.store.as_ref(),
        "another-robot",
        Role::Robot,
        &Actor::cli(),
    )
    .await
    .unwrap();
    let reward = json!({"cp": "Clear the top", "reward": 1.0,
        "state": {"progress_quartile": 1, "contributed_more": "robot", "human_standing_still": false}});
    let outcome =
        json!({"time_elapsed": 900, "remaining_rocks": 0, "victim_harm": 0, "success": true});
    for (path, body) in [("reward", &reward), ("outcome", &outcome)] {
        let response = app
            .client
            .post(format!("{}/v1/episodes/{episode}/{path}", app.base))
            .bearer_auth(&other_robot)
            .json(body)
            .send()
            .await
            .unwrap();
        let (status, code, _) = error_of(response).await;
        assert_eq!((status, code.as_str()), (403, "forbidden"), "{path}");
    }
    // The opening key may, and so may an operator.
    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/reward"),
            Role::Robot,
            &reward,
        )
        .await;
    assert_eq!(response.status(), 200);
    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/reward"),
            Role::Operator,
            &reward,
        )
        .await;
    assert_eq!(response.status(), 200);
    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/outcome"),
            Role::Robot,
            &outcome,
        )
        .await;
    assert_eq!(response.status(), 200);
    let recorded: Value = response.json().await.unwrap();
    assert_eq!(recorded["outcome"]["success"], true);
}
