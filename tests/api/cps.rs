use cpmem::domain::Role;
use reqwest::Method;
use serde_json::{Value, json};

use crate::helpers::{error_of, sample_cp, spawn_app, study_cps};

#[tokio::test]
async fn a_created_cp_reads_back_as_stored() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let id = created["id"].as_str().unwrap();
    assert_eq!(created["version"], 1);
    assert_eq!(created["status"], "active");
    assert_eq!(created["cp_num"], Value::Null);
    assert_eq!(created["participant"], "4081");

    let response = app.get(&format!("/v1/cps/{id}"), Role::Operator).await;
    assert_eq!(response.status(), 200);
    assert_eq!(response.headers()["etag"], "\"1\"");
    let read: Value = response.json().await.unwrap();
    assert_eq!(read, created);
    assert_eq!(read["steps"][0]["human"], Value::Null);
    assert_eq!(
        read["steps"][1]["robot"]["location"],
        "<Right> side of field"
    );
}

#[tokio::test]
async fn the_matrx_box_format_becomes_conditions() {
    let app = spawn_app().await;
    let boxes = json!({
        "cp_name": "Free the victim",
        "participant": 4081,
        "round_num": 2,
        "situation": [
            [{"type": "object", "content": "Large rock"}, {"type": "location", "content": "On top of <Actor>"}, {"type": "actor", "content": "Victim"}],
            [{"type": "object", "content": "Brown rock"}, {"type": "object", "content": "Small rock"}, {"type": "location", "content": "Top of rock pile"}],
            []
        ],
        "HumanAction": [[], [{"type": "action", "content": "Stand still in <location>"}, {"type": "location", "content": "<Left> side of field"}], []],
        "RobotAction": [[{"type": "action", "content": "Pick up <object> in <location>"}, {"type": "object", "content": "Large rock"}], [], []]
    });
    let created = app.create_cp(&boxes).await;
    assert_eq!(
        created["situation"],
        json!([
            {"object": "Large rock", "location": "On top of Victim"},
            {"object": "Brown rock", "location": "Top of rock pile"},
            {"object": "Small rock", "location": "Top of rock pile"}
        ])
    );
    assert_eq!(
        created["steps"].as_array().unwrap().len(),
        2,
        "trailing empty slot dropped"
    );
    assert_eq!(
        created["steps"][1]["human"]["action"],
        "Stand still in <location>"
    );
    assert_eq!(created["outcome"], Value::Null);
}

#[tokio::test]
async fn importing_the_study_gives_209_cps_once() {
    let app = spawn_app().await;
    let first = app.import_study().await;
    assert_eq!(first["created"], 209);
    assert_eq!(first["already_present"], 0);
    let skipped: Vec<u64> = first["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["cp_num"].as_u64().unwrap())
        .collect();
    assert_eq!(
        skipped,
        vec![0, 170],
        "the two CPs without a situation are named"
    );
    assert_eq!(first["skipped"][0]["field"], "situation");

    let second = app.import_study().await;
    assert_eq!(second["created"], 0);
    assert_eq!(second["already_present"], 209);
    assert_eq!(app.cp_count().await, 209);
}

#[tokio::test]
async fn cp_90_round_trips_with_its_situation_steps_and_outcome() {
    let app = spawn_app().await;
    app.import_study().await;
    let page: Value = app.get_json("/v1/cps?cp_num=90", Role::Operator).await;
    let cp = &page["items"][0];
    assert_eq!(page["items"].as_array().unwrap().len(), 1);
    assert_eq!(
        cp["situation"],
        json!([{"object": "Large rock", "location": "Top of rock pile"}])
    );
    let steps = cp["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 2);
    assert!(steps.iter().all(|s| s["human"].is_null()));
    assert_eq!(
        steps[0]["robot"]["action"],
        "Pick up <object> in <location>"
    );
    assert_eq!(steps[1]["robot"]["action"], "Drop <object> in <location>");
    assert_eq!(steps[1]["robot"]["location"], "<Right> side of field");
    assert_eq!(cp["outcome"]["time_elapsed"], 2553);
    assert_eq!(cp["outcome"]["remaining_rocks"], 10);
    assert_eq!(cp["outcome"]["victim_harm"], 300);
    assert_eq!(cp["outcome"]["success"], false);
    let again: Value = app
        .get(
            &format!("/v1/cps/{}", cp["id"].as_str().unwrap()),
            Role::Operator,
        )
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(&again, cp);
}

#[tokio::test]
async fn listing_filters_by_participant_and_pages_with_cursors() {
    let app = spawn_app().await;
    app.import_study().await;
    let study: Vec<Value> = serde_json::from_slice(&std::fs::read(study_cps()).unwrap()).unwrap();
    let expected = study
        .iter()
        .filter(|cp| {
            cp["participant"] == 4081
                && cp["situation"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|b| !b.as_array().unwrap().is_empty())
        })
        .count();
    assert!(expected > 0);

    let page: Value = app
        .get_json("/v1/cps?participant=4081&limit=500", Role::Operator)
        .await;
    let items = page["items"].as_array().unwrap();
    assert_eq!(items.len(), expected);
    assert!(items.iter().all(|cp| cp["participant"] == "4081"));
    assert_eq!(page["next_cursor"], Value::Null);

    // Walk all 209 in pages of 50: no CP twice, none missing.
    let mut seen = std::collections::HashSet::new();
    let mut cursor: Option<String> = None;
    let mut pages = 0;
    loop {
        let path = match &cursor {
            Some(c) => format!("/v1/cps?limit=50&cursor={c}"),
            None => "/v1/cps?limit=50".to_owned(),
        };
        let page: Value = app.get_json(&path, Role::Operator).await;
        pages += 1;
        for cp in page["items"].as_array().unwrap() {
            assert!(
                seen.insert(cp["id"].as_str().unwrap().to_owned()),
                "CP listed twice"
            );
        }
        match page["next_cursor"].as_str() {
            Some(next) => cursor = Some(next.to_owned()),
            None => break,
        }
    }
    assert_eq!(seen.len(), 209);
    assert_eq!(pages, 5);

    let rounds: Value = app
        .get_json("/v1/cps?round=6&status=active&limit=500", Role::Operator)
        .await;
    assert!(
        rounds["items"]
            .as_array()
            .unwrap()
            .iter()
            .all(|cp| cp["round"] == 6)
    );

    // Text search ignores case and brackets.
    let text: Value = app
        .get(
            "/v1/cps?q=LEFT%20side%20of%20field&limit=500",
            Role::Operator,
        )
        .await
        .json()
        .await
        .unwrap();
    let hits = text["items"].as_array().unwrap();
    assert!(!hits.is_empty());
    assert!(
        hits.iter()
            .all(|cp| cp.to_string().contains("<Left> side of field"))
    );
}

#[tokio::test]
async fn two_patches_with_the_same_version_one_wins() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let path = format!("/v1/cps/{}", created["id"].as_str().unwrap());
    let patch = |name: &str| {
        app.request(Method::PATCH, &path, Some(Role::Operator))
            .header("if-match", "1")
            .json(&json!({"name": name}))
            .send()
    };
    let (a, b) = tokio::join!(patch("First"), patch("Second"));
    let mut statuses = vec![a.unwrap().status().as_u16(), b.unwrap().status().as_u16()];
    statuses.sort();
    assert_eq!(statuses, vec![200, 412]);
    let read: Value = app.get_json(&path, Role::Operator).await;
    assert_eq!(read["version"], 2);

    // Without If-Match: 428; a stale one: 412 naming the current version.
    let response = app
        .request(Method::PATCH, &path, Some(Role::Operator))
        .json(&json!({"name": "x"}))
        .send()
        .await
        .unwrap();
    assert_eq!(error_of(response).await.1, "if_match_required");
    let response = app
        .request(Method::PATCH, &path, Some(Role::Operator))
        .header("if-match", "\"1\"")
        .json(&json!({"name": "x"}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 412);
}

#[tokio::test]
async fn a_patch_changes_only_what_it_names() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let path = format!("/v1/cps/{}", created["id"].as_str().unwrap());
    let response = app
        .request(Method::PATCH, &path, Some(Role::Operator))
        .header("if-match", "1")
        .json(&json!({"situation": [{"object": "Small rock", "location": "Bottom of rock pile"}], "participant": null}))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    let patched: Value = response.json().await.unwrap();
    assert_eq!(patched["version"], 2);
    assert_eq!(patched["situation"][0]["object"], "Small rock");
    assert_eq!(patched["situation_flat"]["location"], "Bottom of rock pile");
    assert_eq!(patched["participant"], Value::Null);
    assert_eq!(patched["steps"], created["steps"]);
    assert_eq!(patched["outcome"], created["outcome"]);

    // An invalid patch leaves the CP as it was.
    let response = app
        .request(Method::PATCH, &path, Some(Role::Operator))
        .header("if-match", "2")
        .json(&json!({"steps": vec![sample_cp()["steps"][0].clone(); 6]}))
        .send()
        .await
        .unwrap();
    assert_eq!(
        error_of(response).await,
        (422, "validation_failed".into(), Some("steps".into()))
    );
    let read: Value = app.get_json(&path, Role::Operator).await;
    assert_eq!(read, patched);
}

#[tokio::test]
async fn a_disabled_cp_stays_listed_with_its_reason() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let id = created["id"].as_str().unwrap();
    let response = app
        .post_json(
            &format!("/v1/cps/{id}/disable"),
            Role::Operator,
            &json!({"reason": "drops rocks on the victim"}),
        )
        .await;
    assert_eq!(response.status(), 200);
    let disabled: Value = response.json().await.unwrap();
    assert_eq!(disabled["status"], "disabled");
    assert_eq!(disabled["status_reason"], "drops rocks on the victim");
    assert_eq!(disabled["version"], 2);

    let all: Value = app.get_json("/v1/cps", Role::Operator).await;
    assert_eq!(all["items"][0]["status"], "disabled");
    assert_eq!(
        all["items"][0]["status_reason"],
        "drops rocks on the victim"
    );
    let active: Value = app.get_json("/v1/cps?status=active", Role::Operator).await;
    assert!(active["items"].as_array().unwrap().is_empty());

    let response = app
        .post_json(&format!("/v1/cps/{id}/disable"), Role::Operator, &json!({}))
        .await;
    assert_eq!(
        error_of(response).await,
        (422, "validation_failed".into(), Some("reason".into()))
    );

    let enabled: Value = app
        .post_json(
            &format!("/v1/cps/{id}/enable"),
            Role::Operator,
            &json!({"reason": "fixed"}),
        )
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(enabled["status"], "active");
    assert_eq!(enabled["status_reason"], "fixed");
}

#[tokio::test]
async fn a_deleted_cp_is_gone() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let path = format!("/v1/cps/{}", created["id"].as_str().unwrap());
    let response = app
        .request(Method::DELETE, &path, Some(Role::Admin))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 204);
    assert_eq!(
        error_of(app.get(&path, Role::Operator).await).await.1,
        "not_found"
    );
    let response = app
        .request(Method::DELETE, &path, Some(Role::Admin))
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 404);
    assert_eq!(app.cp_count().await, 0);
}

#[tokio::test]
async fn a_duplicate_cp_num_is_a_conflict() {
    let app = spawn_app().await;
    let mut cp = sample_cp();
    cp["cp_num"] = json!(7);
    app.create_cp(&cp).await;
    let response = app.post_json("/v1/cps", Role::Robot, &cp).await;
    assert_eq!(error_of(response).await.1, "conflict");
    assert_eq!(app.cp_count().await, 1);
}

#[test]
fn cpmem_import_reads_the_study_from_the_folder_cpmem_study_data_names() {
    let data = tempfile::tempdir().unwrap();
    let import = |study: &std::path::Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_cpmem"))
            .arg("import")
            .env("CPMEM_STUDY_DATA", study)
            .env("CPMEM_STORE", "embedded")
            .env("CPMEM_DATA_DIR", data.path())
            .env("CPMEM_LOG", "warn")
            .output()
            .expect("the cpmem binary runs")
    };
    let missing = import(std::path::Path::new("/nowhere/co-learning"));
    assert!(!missing.status.success());
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(
        stderr.contains("CPMEM_STUDY_DATA") && stderr.contains("/nowhere/co-learning"),
        "{stderr}"
    );

    let study = study_cps();
    let found = import(study.parent().unwrap());
    let stdout = String::from_utf8_lossy(&found.stdout);
    assert!(
        found.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&found.stderr)
    );
    assert!(stdout.contains("imported 209 CPs"), "{stdout}");
}
