//! The robot endpoints over HTTP: episodes and preload, tick match against a
//! brute-force evaluation of the semantics, the box rules, decisions, outcomes and the
//! study's per-round table.

use std::collections::{BTreeSet, HashMap};
use std::time::{Duration, Instant};

use cpmem::domain::Role;
use rand::rngs::StdRng;
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use reqwest::Method;
use serde_json::{Value, json};

use crate::helpers::{TestApp, error_of, spawn_app};

fn outcomes_csv() -> std::path::PathBuf {
    crate::helpers::study_file(cpmem::config::STUDY_ROUNDS)
}

async fn cp_by_num(app: &TestApp, cp_num: u32) -> Value {
    let page: Value = app
        .get_json(&format!("/v1/cps?cp_num={cp_num}"), Role::Operator)
        .await;
    page["items"][0].clone()
}

async fn all_cps(app: &TestApp) -> Vec<Value> {
    let mut out = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let path = match &cursor {
            Some(c) => format!("/v1/cps?limit=500&cursor={c}"),
            None => "/v1/cps?limit=500".to_owned(),
        };
        let page: Value = app.get_json(&path, Role::Operator).await;
        out.extend(page["items"].as_array().unwrap().iter().cloned());
        match page["next_cursor"].as_str() {
            Some(c) => cursor = Some(c.to_owned()),
            None => return out,
        }
    }
}

async fn open_episode(app: &TestApp, condition: Option<&str>) -> Value {
    let mut body = json!({"participant": 4081, "round": 2});
    if let Some(c) = condition {
        body["condition"] = json!(c);
    }
    let response = app.post_json("/v1/episodes", Role::Robot, &body).await;
    assert_eq!(response.status(), 201);
    response.json().await.unwrap()
}

async fn tick(app: &TestApp, path: &str, body: &Value) -> Value {
    let response = app.post_json(path, Role::Robot, body).await;
    assert_eq!(response.status(), 200, "{path}");
    response.json().await.unwrap()
}

fn ids(answer: &Value) -> Vec<String> {
    answer["matches"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["id"].as_str().unwrap().to_owned())
        .collect()
}

/// Facts that satisfy every condition of `cp`: one fact per condition.
fn facts_for(cp: &Value) -> Value {
    Value::Array(cp["situation"].as_array().unwrap().to_vec())
}

/// Imports the study and waits until the index has caught up with the store.
async fn import_indexed(app: &TestApp) {
    app.import_study().await;
    let cp = cp_by_num(app, 40).await;
    let id = cp["id"].as_str().unwrap().to_owned();
    eventually("the imported CPs are indexed", || async {
        ids(&tick(
            app,
            "/v1/match",
            &json!({"facts": facts_for(&cp), "limit": 100000}),
        )
        .await)
        .contains(&id)
    })
    .await;
}

/// Retries `check` until it holds (the index follows the store within a second).
async fn eventually<F, Fut>(what: &str, mut check: F)
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = bool>,
{
    let deadline = Instant::now() + Duration::from_secs(5);
    while !check().await {
        assert!(Instant::now() < deadline, "never happened: {what}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

#[tokio::test]
async fn a_pinned_cp_is_preloaded_until_disabled_and_then_stops_matching() {
    let app = spawn_app().await;
    import_indexed(&app).await;
    let cp = cp_by_num(&app, 40).await;
    let id = cp["id"].as_str().unwrap().to_owned();

    let empty = open_episode(&app, Some("memory")).await;
    assert_eq!(empty["preload"], json!([]));
    assert_eq!(empty["selection"]["source"], "none");

    let response = app
        .request(Method::PUT, "/v1/preload", Some(Role::Operator))
        .json(&json!({"cps": [id]}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    assert_eq!(
        app.get("/v1/preload", Role::Operator)
            .await
            .json::<Value>()
            .await
            .unwrap()["cps"],
        json!([id])
    );

    let episode = open_episode(&app, Some("memory")).await;
    assert_eq!(episode["selection"]["source"], "pin");
    assert_eq!(episode["preload"].as_array().unwrap().len(), 1);
    assert_eq!(
        episode["preload"][0], cp,
        "the preload carries the CP in full"
    );
    let control = open_episode(&app, Some("control")).await;
    assert_eq!(control["preload"], json!([]));
    assert_eq!(control["selection"]["source"], "control");

    let match_path = format!("/v1/episodes/{}/match", episode["id"].as_str().unwrap());
    let body = json!({"facts": facts_for(&cp), "limit": 1000, "include": ["cp"]});
    let answer = tick(&app, &match_path, &body).await;
    assert_eq!(ids(&answer)[0], id, "the preloaded CP ranks first");
    assert_eq!(answer["matches"][0]["source"], "preload");
    assert_eq!(answer["matches"][0]["cp"], cp);

    let response = app
        .post_json(
            &format!("/v1/cps/{id}/disable"),
            Role::Operator,
            &json!({"reason": "misleading"}),
        )
        .await;
    assert_eq!(response.status(), 200);
    let after = open_episode(&app, Some("memory")).await;
    assert_eq!(
        after["preload"],
        json!([]),
        "a disabled CP is never preloaded"
    );
    eventually("the disabled CP stops matching", || async {
        let a = tick(&app, &match_path, &body).await;
        let b = tick(&app, "/v1/match", &body).await;
        !ids(&a).contains(&id) && !ids(&b).contains(&id)
    })
    .await;
    // Pinning a disabled CP is refused.
    let response = app
        .request(Method::PUT, "/v1/preload", Some(Role::Operator))
        .json(&json!({"cps": [id]}))
        .send()
        .await
        .unwrap();
    assert_eq!(
        error_of(response).await,
        (422, "validation_failed".into(), Some("cps[0]".into()))
    );
    // Robots cannot pin.
    let response = app
        .request(Method::PUT, "/v1/preload", Some(Role::Robot))
        .json(&json!({"cps": []}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 403);
}

/// The semantics of ARCHITECTURE.md "Conditions" and "The stop rule", written independently of the service.
mod oracle {
    use serde_json::Value;

    pub fn norm(s: &str) -> String {
        s.replace(['<', '>'], "")
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
            .to_lowercase()
    }

    fn fact_locations(fact: &Value) -> Option<Vec<String>> {
        match &fact["location"] {
            Value::Null => None,
            Value::String(s) => Some(vec![norm(s)]),
            Value::Array(list) => Some(list.iter().map(|l| norm(l.as_str().unwrap())).collect()),
            other => panic!("bad location {other}"),
        }
    }

    fn condition_held_by(condition: &Value, fact: &Value) -> bool {
        for key in ["object", "actor"] {
            if let Some(want) = condition[key].as_str()
                && fact[key].as_str().map(norm) != Some(norm(want))
            {
                return false;
            }
        }
        if let Some(want) = condition["location"].as_str()
            && !fact_locations(fact).is_some_and(|ls| ls.contains(&norm(want)))
        {
            return false;
        }
        true
    }

    pub fn holds(cp: &Value, facts: &[Value]) -> bool {
        let conditions = cp["situation"].as_array().unwrap();
        !conditions.is_empty()
            && conditions
                .iter()
                .all(|c| facts.iter().any(|f| condition_held_by(c, f)))
    }
}

/// A spelling the MATRX agent might send for a vocabulary string.
fn perturb(rng: &mut StdRng, s: &str) -> String {
    let mut out: String = match rng.random_range(0..4) {
        0 => s.to_uppercase(),
        1 => s.to_lowercase(),
        _ => s.to_owned(),
    };
    if rng.random_bool(0.3) {
        // Bracket a word, as the editor writes `<Left>`, or drop existing brackets.
        out = if out.contains('<') {
            out.replace(['<', '>'], "")
        } else {
            let mut words: Vec<String> = out.split(' ').map(str::to_owned).collect();
            let i = rng.random_range(0..words.len());
            words[i] = format!("<{}>", words[i]);
            words.join(" ")
        };
    }
    if rng.random_bool(0.2) {
        out = format!("  {}  ", out.replace(' ', "   "));
    }
    out
}

fn random_fact(
    rng: &mut StdRng,
    vocab: &HashMap<&str, Vec<String>>,
    base: Option<&Value>,
) -> Value {
    let mut fact = serde_json::Map::new();
    for key in ["object", "location", "actor"] {
        let from_base = base.and_then(|b| b[key].as_str()).map(str::to_owned);
        let include = if from_base.is_some() {
            rng.random_bool(0.92)
        } else {
            rng.random_bool(0.4)
        };
        if !include {
            continue;
        }
        let pick = |rng: &mut StdRng| -> String {
            if rng.random_bool(0.08) {
                format!("unknown thing {}", rng.random_range(0..5))
            } else {
                vocab[key].choose(rng).unwrap().clone()
            }
        };
        let value = from_base.clone().unwrap_or_else(|| pick(rng));
        if key == "location" && rng.random_bool(0.4) {
            let mut names = vec![perturb(rng, &value)];
            for _ in 0..rng.random_range(0..3) {
                let other = pick(rng);
                names.push(perturb(rng, &other));
            }
            let at = rng.random_range(0..names.len());
            let len = names.len();
            names.swap(0, at.min(len - 1));
            fact.insert(key.into(), json!(names));
        } else {
            fact.insert(key.into(), json!(perturb(rng, &value)));
        }
    }
    if fact.is_empty() {
        fact.insert("actor".into(), json!(perturb(rng, &vocab["actor"][0])));
    }
    Value::Object(fact)
}

#[tokio::test]
async fn tick_matches_equal_a_brute_force_evaluation_over_all_stored_cps() {
    let app = spawn_app().await;
    import_indexed(&app).await;
    // A few disabled CPs must never match.
    let mut cps = all_cps(&app).await;
    let mut last_disabled = String::new();
    for cp in cps.iter().step_by(40) {
        let id = cp["id"].as_str().unwrap();
        last_disabled = id.to_owned();
        let r = app
            .post_json(
                &format!("/v1/cps/{id}/disable"),
                Role::Operator,
                &json!({"reason": "test"}),
            )
            .await;
        assert_eq!(r.status(), 200);
    }
    cps = all_cps(&app).await;
    let disabled = cps.iter().filter(|c| c["status"] == "disabled").count();
    assert_eq!((cps.len(), disabled), (209, 6));
    // The index applies changes in order, so once the last disable is seen all are.
    let probe = cps
        .iter()
        .find(|c| c["id"] == last_disabled.as_str())
        .unwrap()
        .clone();
    eventually("the index drops the disabled CPs", || async {
        let a = tick(
            &app,
            "/v1/match",
            &json!({"facts": facts_for(&probe), "limit": 1000}),
        )
        .await;
        !ids(&a).contains(&probe["id"].as_str().unwrap().to_owned())
    })
    .await;

    let mut vocab: HashMap<&str, BTreeSet<String>> = HashMap::new();
    for cp in &cps {
        for c in cp["situation"].as_array().unwrap() {
            for key in ["object", "location", "actor"] {
                if let Some(v) = c[key].as_str() {
                    vocab.entry(key).or_default().insert(v.to_owned());
                }
            }
        }
    }
    let vocab: HashMap<&str, Vec<String>> = vocab
        .into_iter()
        .map(|(k, v)| (k, v.into_iter().collect()))
        .collect();
    let active: Vec<&Value> = cps.iter().filter(|c| c["status"] == "active").collect();

    let mut rng = StdRng::seed_from_u64(6);
    let mut non_empty = 0;
    for round in 0..1000 {
        let mut facts = Vec::new();
        // Half the sets are built around some CPs' conditions, so many CPs hold.
        if round % 2 == 0 {
            for _ in 0..rng.random_range(1..=3) {
                let cp = *active.choose(&mut rng).unwrap();
                for c in cp["situation"].as_array().unwrap() {
                    facts.push(random_fact(&mut rng, &vocab, Some(c)));
                }
            }
        }
        for _ in 0..rng.random_range(0..5) {
            facts.push(random_fact(&mut rng, &vocab, None));
        }
        let answer = tick(&app, "/v1/match", &json!({"facts": facts, "limit": 100000})).await;
        let got: BTreeSet<String> = ids(&answer).into_iter().collect();
        let want: BTreeSet<String> = cps
            .iter()
            .filter(|c| c["status"] == "active" && oracle::holds(c, &facts))
            .map(|c| c["id"].as_str().unwrap().to_owned())
            .collect();
        assert_eq!(
            got,
            want,
            "fact set {round}: {}",
            Value::Array(facts.clone())
        );
        assert_eq!(answer["total"], want.len());
        non_empty += usize::from(!want.is_empty());
    }
    assert!(
        non_empty > 300,
        "only {non_empty} of 1000 fact sets made any CP hold"
    );
}

#[tokio::test]
async fn matches_are_ordered_limited_and_explained() {
    let app = spawn_app().await;
    import_indexed(&app).await;
    let facts = json!([
        {"object": "Large rock", "location": ["Top of rock pile", "Rock pile"]},
        {"object": "Small rock", "location": "top of ROCK pile"},
        {"object": "Brown rock", "location": "Top of rock pile"},
        {"actor": "Human", "location": "<Left> side of field"}
    ]);
    let answer = tick(
        &app,
        "/v1/match",
        &json!({"facts": facts, "limit": 100000, "explain": true, "include": ["cp"]}),
    )
    .await;
    let matches = answer["matches"].as_array().unwrap();
    assert!(matches.len() >= 5, "{answer}");
    let key = |m: &Value| {
        let o = &m["cp"]["outcome"];
        let success = o["success"].as_bool().map_or(0, |s| 1 + u8::from(s));
        let rocks = o["remaining_rocks"].as_u64().unwrap_or(u64::MAX);
        (
            std::cmp::Reverse(success),
            rocks,
            std::cmp::Reverse(m["cp"]["situation"].as_array().unwrap().len()),
        )
    };
    for pair in matches.windows(2) {
        assert!(
            key(&pair[0]) <= key(&pair[1]),
            "order broken: {} then {}",
            pair[0]["cp"]["cp_num"],
            pair[1]["cp"]["cp_num"]
        );
        assert!(pair[0]["score"].as_f64() >= pair[1]["score"].as_f64());
    }
    for m in matches {
        let table = m["conditions"].as_array().unwrap();
        assert_eq!(table.len(), m["cp"]["situation"].as_array().unwrap().len());
        assert!(
            table.iter().all(|t| t["fact"].is_u64()),
            "every condition of a match has a fact"
        );
    }
    let misses = answer["near_misses"].as_array().unwrap();
    assert!(!misses.is_empty());
    for miss in misses {
        assert!(
            miss["conditions"]
                .as_array()
                .unwrap()
                .iter()
                .any(|t| t["fact"].is_null())
        );
    }
    let limited = tick(&app, "/v1/match", &json!({"facts": facts, "limit": 2})).await;
    assert_eq!(limited["matches"].as_array().unwrap().len(), 2);
    assert_eq!(limited["total"], answer["total"]);
    assert!(limited["matches"][0].get("conditions").is_none());
    assert_eq!(ids(&limited), ids(&answer)[..2].to_vec());
}

#[tokio::test]
async fn malformed_facts_get_a_4xx_naming_the_field() {
    let app = spawn_app().await;
    let long = "x".repeat(201);
    let cases: Vec<(Value, &str)> = vec![
        (json!({}), "facts"),
        (json!({"facts": "Large rock"}), "facts"),
        (json!({"facts": [{}]}), "facts[0]"),
        (json!({"facts": [{"colour": "red"}]}), "facts[0]"),
        (json!({"facts": [{"object": 3}]}), "facts[0].object"),
        (
            json!({"facts": [{"object": "a"}, {"object": "   "}]}),
            "facts[1].object",
        ),
        (
            json!({"facts": [{"location": ["a", 7]}]}),
            "facts[0].location",
        ),
        (
            json!({"facts": [{"location": ["a", "<>"]}]}),
            "facts[0].location[1]",
        ),
        (json!({"facts": [{"actor": long}]}), "facts[0].actor"),
        (json!({"facts": [{"actor": "a\u{0}b"}]}), "facts[0].actor"),
        (json!({"facts": [], "limit": 0}), "limit"),
        (json!({"facts": [], "verbose": true}), ""),
    ];
    for (body, field) in cases {
        let response = app.post_json("/v1/match", Role::Robot, &body).await;
        let (status, code, got) = error_of(response).await;
        assert_eq!(
            (status, code.as_str()),
            (422, "validation_failed"),
            "{body}"
        );
        assert!(
            got.as_deref().unwrap_or("").starts_with(field),
            "{body}: field {got:?}"
        );
    }
    let too_many: Vec<Value> = (0..513).map(|_| json!({"object": "Large rock"})).collect();
    let response = app
        .post_json("/v1/match", Role::Robot, &json!({"facts": too_many}))
        .await;
    assert_eq!(error_of(response).await.2.as_deref(), Some("facts"));
    let response = app
        .request(Method::POST, "/v1/match", Some(Role::Robot))
        .header("content-type", "application/json")
        .body("{\"facts\": [")
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 400);
    let response = app
        .request(Method::POST, "/v1/match", None)
        .json(&json!({"facts": []}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 401);
    let unknown = uuid::Uuid::new_v4();
    let response = app
        .post_json(
            &format!("/v1/episodes/{unknown}/match"),
            Role::Robot,
            &json!({"facts": []}),
        )
        .await;
    assert_eq!(response.status(), 404);
    let episode = open_episode(&app, None).await;
    let path = format!("/v1/episodes/{}/match", episode["id"].as_str().unwrap());
    let bad_state = json!({"facts": [], "state": {"progress_quartile": 9, "contributed_more": "human", "human_standing_still": true}});
    let (status, _, field) = error_of(app.post_json(&path, Role::Robot, &bad_state).await).await;
    assert_eq!(
        (status, field.as_deref()),
        (422, Some("state.progress_quartile"))
    );
}

#[tokio::test]
async fn the_study_awkward_boxes_become_the_conditions_the_rules_say_and_match_so() {
    let app = spawn_app().await;
    import_indexed(&app).await;
    let c = |object: &str, location: &str| json!({"object": object, "location": location});
    let cases = [
        (
            26,
            vec![
                c("Brown rock", "Top of rock pile"),
                c("Small rock", "Top of rock pile"),
            ],
        ),
        (
            30,
            vec![
                c("Large rock", "Top of rock pile"),
                c("Brown rock", "Top of rock pile"),
                c("Small rock", "Top of rock pile"),
            ],
        ),
        (37, vec![c("Brown rock", "On top of Large rock")]),
        (40, vec![c("Large rock", "On top of Small rock")]),
        (146, vec![c("Small rock", "On top of Victim")]),
    ];
    for (cp_num, conditions) in cases {
        let cp = cp_by_num(&app, cp_num).await;
        assert_eq!(cp["situation"], json!(conditions), "cp_num {cp_num}");
        let id = cp["id"].as_str().unwrap().to_owned();
        // All subjects present in their location: the CP holds.
        let answer = tick(
            &app,
            "/v1/match",
            &json!({"facts": conditions, "limit": 100000}),
        )
        .await;
        assert!(ids(&answer).contains(&id), "cp_num {cp_num} should hold");
        // Drop one condition's fact: it must not.
        let partial: Vec<Value> = conditions[1..].to_vec();
        if !partial.is_empty() {
            let answer = tick(
                &app,
                "/v1/match",
                &json!({"facts": partial, "limit": 100000}),
            )
            .await;
            assert!(
                !ids(&answer).contains(&id),
                "cp_num {cp_num} should not hold without its first subject"
            );
        }
        // The filler object (or actor) alone in the placeholder's literal place is no match.
        let literal: Vec<Value> = conditions
            .iter()
            .map(|c| json!({"object": c["object"], "location": ["On top of <Object>", "On top of <Actor>", "Top of rock"]}))
            .collect();
        let answer = tick(
            &app,
            "/v1/match",
            &json!({"facts": literal, "limit": 100000}),
        )
        .await;
        assert!(
            !ids(&answer).contains(&id),
            "cp_num {cp_num} matched an unfilled placeholder"
        );
    }
}

fn state() -> Value {
    json!({"progress_quartile": 2, "contributed_more": "robot", "human_standing_still": false})
}

async fn reward(app: &TestApp, episode: &str, cp: &str, value: f64) -> Value {
    let body = json!({"cp": cp, "state": state(), "reward": value});
    let response = app
        .post_json(
            &format!("/v1/episodes/{episode}/reward"),
            Role::Robot,
            &body,
        )
        .await;
    assert_eq!(response.status(), 200);
    response.json().await.unwrap()
}

/// UCB1 as the issue states it, from the rewards the test reported.
fn ucb(rewards: &[f64], total: usize) -> f64 {
    let n = rewards.len() as f64;
    rewards.iter().sum::<f64>() / n + (2.0 * (total as f64).ln() / n).sqrt()
}

#[tokio::test]
async fn the_decision_follows_ucb_over_cps_that_hold_only() {
    let app = spawn_app().await;
    let make = |name: &str, object: &str, end: Option<&str>| {
        // The episode's own team's CPs: its memory.
        let mut cp = json!({
            "name": name,
            "participant": "4081",
            "situation": [{"object": object, "location": "Decision field"}],
            "steps": [{"robot": {"action": "Pick up <object> in <location>", "object": object}}]
        });
        if let Some(end) = end {
            cp["end_conditions"] = json!([{"object": end}]);
        }
        cp
    };
    let a = app
        .create_cp(&make("A", "Decision rock A", Some("Done marker")))
        .await;
    let b = app.create_cp(&make("B", "Decision rock B", None)).await;
    let c = app.create_cp(&make("C", "Decision rock C", None)).await;
    let (a, b, c) = (
        a["id"].as_str().unwrap(),
        b["id"].as_str().unwrap(),
        c["id"].as_str().unwrap(),
    );
    let episode = open_episode(&app, Some("memory")).await;
    let eid = episode["id"].as_str().unwrap();
    let path = format!("/v1/episodes/{eid}/match");
    let facts = json!([
        {"object": "Decision rock A", "location": "Decision field"},
        {"object": "Decision rock B", "location": ["Decision field", "Elsewhere"]}
    ]);
    // C does not hold, however well it has done.
    for _ in 0..5 {
        reward(&app, eid, c, 100.0).await;
    }
    let mut rewards_a = vec![1.0, 0.5, 0.9];
    for r in &rewards_a {
        reward(&app, eid, a, *r).await;
    }
    eventually("the new CPs are indexed", || async {
        tick(&app, &path, &json!({"facts": facts})).await["total"] == 2
    })
    .await;
    let decide = || async {
        let answer = tick(&app, &path, &json!({"facts": facts, "state": state()})).await;
        answer["decision"].as_str().unwrap().to_owned()
    };
    assert_eq!(
        decide().await,
        format!("start {b}"),
        "an untried CP that holds goes first"
    );

    let mut rewards_b = vec![0.1];
    let stats = reward(&app, eid, b, 0.1).await;
    assert_eq!(stats["n"], 1);
    for step in 0..6 {
        let total = rewards_a.len() + rewards_b.len();
        let (ua, ub) = (ucb(&rewards_a, total), ucb(&rewards_b, total));
        let expected = if ub > ua { b } else { a };
        let answer = tick(&app, &path, &json!({"facts": facts, "state": state()})).await;
        assert_eq!(
            answer["decision"],
            format!("start {expected}"),
            "step {step}: ucb a {ua}, b {ub}"
        );
        let scores = answer["decision_scores"].as_array().unwrap();
        assert_eq!(scores.len(), 2, "only CPs that hold are scored");
        assert!(scores.iter().all(|s| s["cp"] != c));
        // Feed the chosen one a reward, as an agent would.
        let r = if expected == a { 0.2 } else { 0.8 };
        reward(&app, eid, expected, r).await;
        if expected == a {
            rewards_a.push(r)
        } else {
            rewards_b.push(r)
        }
    }
    // A different state has its own statistics: everything untried, ranking order.
    let other = json!({"facts": facts, "state": {"progress_quartile": 4, "contributed_more": "equal", "human_standing_still": true}});
    let answer = tick(&app, &path, &other).await;
    assert_eq!(answer["decision"], format!("start {}", ids(&answer)[0]));
    // Nothing holds: none.
    let answer = tick(
        &app,
        &path,
        &json!({"facts": [{"object": "Decision rock C"}], "state": state()}),
    )
    .await;
    assert_eq!(answer["decision"], "none");
    // Executing A: continue until its end conditions hold, then stop.
    let answer = tick(&app, &path, &json!({"facts": facts, "executing_cp": a})).await;
    assert_eq!(answer["decision"], "continue");
    let mut done = facts.as_array().unwrap().clone();
    done.push(json!({"object": "done MARKER"}));
    let answer = tick(&app, &path, &json!({"facts": done, "executing_cp": a})).await;
    assert_eq!(answer["decision"], "stop");
    let a_match = answer["matches"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["id"] == a)
        .unwrap();
    assert_eq!(a_match["end_conditions_hold"], true);
}

#[tokio::test]
async fn an_episode_cp_is_linked_and_gets_the_round_outcome() {
    let app = spawn_app().await;
    let episode = open_episode(&app, Some("memory")).await;
    let eid = episode["id"].as_str().unwrap();
    let boxes = json!({
        "cp_name": "Free the victim",
        "situation": [[{"type": "object", "content": "Large rock"}, {"type": "location", "content": "On top of <Actor>"}, {"type": "actor", "content": "Victim"}]],
        "HumanAction": [[]],
        "RobotAction": [[{"type": "action", "content": "Pick up <object> in <location>"}, {"type": "object", "content": "Large rock"}]]
    });
    let response = app
        .post_json(&format!("/v1/episodes/{eid}/cps"), Role::Robot, &boxes)
        .await;
    assert_eq!(response.status(), 201);
    let cp: Value = response.json().await.unwrap();
    assert_eq!(
        (cp["participant"].as_str(), cp["round"].as_u64()),
        (Some("4081"), Some(2))
    );
    assert_eq!(cp["episode_id"], eid);
    assert_eq!(
        cp["situation"],
        json!([{"object": "Large rock", "location": "On top of Victim"}])
    );

    let outcome =
        json!({"time_elapsed": 1800, "remaining_rocks": 0, "victim_harm": 100, "success": true});
    let response = app
        .post_json(
            &format!("/v1/episodes/{eid}/outcome"),
            Role::Robot,
            &outcome,
        )
        .await;
    assert_eq!(response.status(), 200);
    let recorded: Value = response.json().await.unwrap();
    assert_eq!(recorded["outcome"]["success"], true);
    let read: Value = app
        .get(
            &format!("/v1/cps/{}", cp["id"].as_str().unwrap()),
            Role::Operator,
        )
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(read["outcome"]["time_elapsed"], 1800);
    assert_eq!(read["outcome"]["success"], true);
    assert_eq!(read["version"], 2);
    let again = app
        .post_json(
            &format!("/v1/episodes/{eid}/outcome"),
            Role::Robot,
            &outcome,
        )
        .await;
    assert_eq!(again.status(), 409);
    let bad = app
        .post_json(
            &format!("/v1/episodes/{eid}/outcome"),
            Role::Robot,
            &json!({"time_elapsed": 1}),
        )
        .await;
    assert_eq!(error_of(bad).await.0, 422);
    // The robot's episode shows up in the per-round table under its condition.
    let table: Value = app.get_json("/v1/study/rounds", Role::Operator).await;
    let row = table["rounds"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["condition"] == "memory")
        .unwrap();
    assert_eq!(
        (
            row["round"].as_u64(),
            row["n"].as_u64(),
            row["success_rate"].as_f64()
        ),
        (Some(2), Some(1), Some(1.0))
    );
}

#[tokio::test]
async fn study_rounds_after_importing_the_outcomes_equal_the_csv() {
    let app = spawn_app().await;
    let bytes = std::fs::read(outcomes_csv()).expect("the outcomes CSV reads");
    let post = || async {
        app.request(Method::POST, "/v1/import-outcomes", Some(Role::Admin))
            .header("content-type", "text/csv")
            .body(bytes.clone())
            .send()
            .await
            .unwrap()
    };
    let first = post().await;
    let status = first.status();
    let first: Value = first.json().await.unwrap();
    assert_eq!(status, 200, "{first}");
    // From the CSV itself: (condition, round) → wins, known, rows, time values.
    let mut reader = csv::Reader::from_path(outcomes_csv()).unwrap();
    let headers = reader.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let (cond, round, success, tick_col) = (
        col("Condition"),
        col("Roundnr"),
        col("success"),
        col("corrected_tick"),
    );
    #[derive(Default)]
    struct Want {
        rows: usize,
        wins: usize,
        known: usize,
        ticks: Vec<f64>,
        ticks_na: usize,
    }
    let mut want: HashMap<(String, u64), Want> = HashMap::new();
    let mut rows = 0;
    let mut na_values = 0;
    for record in reader.records() {
        let record = record.unwrap();
        rows += 1;
        let w = want
            .entry((record[cond].to_owned(), record[round].parse().unwrap()))
            .or_default();
        w.rows += 1;
        if record[success] != *"NA" {
            w.known += 1;
            w.wins += usize::from(&record[success] == "win");
        }
        match record[tick_col].parse::<f64>() {
            Ok(t) => w.ticks.push(t),
            Err(_) => w.ticks_na += 1,
        }
        na_values += [
            "corrected_tick",
            "remaining_rocks",
            "victim_harm",
            "success",
        ]
        .iter()
        .filter(|c| &record[col(c)] == "NA")
        .count();
    }
    assert_eq!(first["read"], rows);
    assert_eq!(first["created"], rows);
    assert_eq!(first["missing_values"], na_values);
    assert!(na_values > 0, "the CSV has NA values to skip");

    let table: Value = app.get_json("/v1/study/rounds", Role::Operator).await;
    let table = table["rounds"].as_array().unwrap();
    assert_eq!(table.len(), want.len());
    let mut c3_rows = 0;
    for row in table {
        let key = (
            row["condition"].as_str().unwrap().to_owned(),
            row["round"].as_u64().unwrap(),
        );
        let w = &want[&key];
        assert_eq!(row["n"], w.rows, "{key:?}");
        let rate = w.wins as f64 / w.known as f64;
        assert!(
            (row["success_rate"].as_f64().unwrap() - rate).abs() < 1e-12,
            "{key:?}"
        );
        assert_eq!(row["success_missing"], w.rows - w.known);
        let mean = w.ticks.iter().sum::<f64>() / w.ticks.len() as f64;
        assert!(
            (row["time_elapsed"]["mean"].as_f64().unwrap() - mean).abs() < 1e-9,
            "{key:?}"
        );
        assert_eq!(row["time_elapsed"]["missing"], w.ticks_na);
        assert_eq!(row["time_elapsed"]["n"], w.ticks.len());
        c3_rows += usize::from(key.0 == "C3");
    }
    assert_eq!(c3_rows, 8, "C3 has all eight rounds");

    let again: Value = post().await.json().await.unwrap();
    assert_eq!(
        (again["created"].as_u64(), again["already_present"].as_u64()),
        (Some(0), Some(rows as u64))
    );
    let table_again: Value = app.get_json("/v1/study/rounds", Role::Operator).await;
    assert_eq!(table_again["rounds"].as_array().unwrap(), table);

    let wrong_type = app
        .request(Method::POST, "/v1/import-outcomes", Some(Role::Admin))
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(wrong_type.status(), 415);
    let missing = app
        .request(Method::POST, "/v1/import-outcomes", Some(Role::Admin))
        .header("content-type", "text/csv")
        .body("Participant,Condition\n1,C1\n")
        .send()
        .await
        .unwrap();
    assert_eq!(
        error_of(missing).await,
        (422, "validation_failed".into(), Some("Roundnr".into()))
    );
    let robot = app
        .request(Method::POST, "/v1/import-outcomes", Some(Role::Robot))
        .header("content-type", "text/csv")
        .body("x")
        .send()
        .await
        .unwrap();
    assert_eq!(robot.status(), 403);
}
