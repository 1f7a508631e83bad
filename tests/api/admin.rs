//! API keys over HTTP, and the audit log of operator and admin changes.

use cpmem::domain::Role;
use reqwest::Method;
use serde_json::{Value, json};

use crate::helpers::{error_of, sample_cp, spawn_app, spawn_app_with, spawn_replica};

#[tokio::test]
async fn a_key_created_over_http_works_until_revoked() {
    let app = spawn_app().await;
    let response = app
        .post_json(
            "/v1/keys",
            Role::Admin,
            &json!({"name": "rescue-bot-7", "role": "robot"}),
        )
        .await;
    assert_eq!(response.status(), 201);
    let created: Value = response.json().await.unwrap();
    let secret = created["secret"].as_str().unwrap().to_owned();
    let id = created["key"]["id"].as_str().unwrap().to_owned();
    assert!(secret.starts_with("cpmem_"));

    let use_key = || {
        app.client
            .post(format!("{}/v1/cps", app.base))
            .bearer_auth(&secret)
            .json(&sample_cp())
            .send()
    };
    assert_eq!(use_key().await.unwrap().status(), 201);
    // a robot key may not read the operator's list
    let listing = app
        .client
        .get(format!("{}/v1/cps", app.base))
        .bearer_auth(&secret)
        .send()
        .await
        .unwrap();
    assert_eq!(listing.status(), 403);

    let keys: Value = app.get_json("/v1/keys", Role::Admin).await;
    let listed = keys
        .as_array()
        .unwrap()
        .iter()
        .find(|k| k["id"] == id.as_str())
        .expect("new key listed");
    assert_eq!(listed["role"], "robot");
    assert!(
        !keys.to_string().contains(&secret),
        "the list never shows a secret"
    );

    let revoked = app
        .request(Method::DELETE, &format!("/v1/keys/{id}"), Some(Role::Admin))
        .send()
        .await
        .unwrap();
    assert_eq!(revoked.status(), 200);
    assert_eq!(
        use_key().await.unwrap().status(),
        401,
        "a revoked key stops working at once"
    );
    let again = app
        .request(Method::DELETE, &format!("/v1/keys/{id}"), Some(Role::Admin))
        .send()
        .await
        .unwrap();
    assert_eq!(again.status(), 404);
}

#[tokio::test]
async fn operator_changes_are_audited_with_who_and_versions() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let id = created["id"].as_str().unwrap();
    let patched = app
        .request(
            Method::PATCH,
            &format!("/v1/cps/{id}"),
            Some(Role::Operator),
        )
        .header("if-match", "1")
        .json(&json!({"name": "Clear the top, then the left"}))
        .send()
        .await
        .unwrap();
    assert_eq!(patched.status(), 200);
    let disabled = app
        .post_json(
            &format!("/v1/cps/{id}/disable"),
            Role::Operator,
            &json!({"reason": "unsafe near the victim"}),
        )
        .await;
    assert_eq!(disabled.status(), 200);

    let audit: Value = app
        .get_json(&format!("/v1/audit?target={id}"), Role::Operator)
        .await;
    let entries = audit["items"].as_array().unwrap();
    let actions: Vec<&str> = entries
        .iter()
        .map(|e| e["action"].as_str().unwrap())
        .collect();
    assert_eq!(actions.len(), 3, "create, update, disable: {audit}");
    let update = entries
        .iter()
        .find(|e| e["action"].as_str().unwrap().contains("update"))
        .expect("update audited");
    assert_eq!(update["actor"], "test-operator");
    assert_eq!(update["role"], "operator");
    assert_eq!(update["before_version"], 1);
    assert_eq!(update["after_version"], 2);
    let disable = &entries[0];
    assert!(
        disable["action"].as_str().unwrap().contains("disable"),
        "newest first: {audit}"
    );
    assert!(
        disable["detail"]
            .to_string()
            .contains("unsafe near the victim")
    );

    let keys_audit: Value = app.get_json("/v1/audit", Role::Operator).await;
    assert!(
        keys_audit["items"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["action"].as_str().unwrap().contains("key")),
        "key creation is audited too"
    );
}

/// The id of the key listed under `name`.
async fn key_id(app: &crate::helpers::TestApp, name: &str) -> String {
    let keys: Value = app.get_json("/v1/keys", Role::Admin).await;
    keys.as_array()
        .unwrap()
        .iter()
        .find(|k| k["name"] == name && k["revoked_at"].is_null())
        .unwrap_or_else(|| panic!("no live key {name} in {keys}"))["id"]
        .as_str()
        .unwrap()
        .to_owned()
}

async fn revoke(app: &crate::helpers::TestApp, id: &str) -> reqwest::Response {
    app.request(Method::DELETE, &format!("/v1/keys/{id}"), Some(Role::Admin))
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn the_last_admin_key_cannot_be_revoked_and_the_answer_says_why() {
    let app = spawn_app().await;
    let only_admin = key_id(&app, "test-admin").await;
    let (status, code, _) = error_of(revoke(&app, &only_admin).await).await;
    assert_eq!((status, code.as_str()), (409, "conflict"));
    let response = revoke(&app, &only_admin).await;
    let body: Value = response.json().await.unwrap();
    let message = body["error"]["message"].as_str().unwrap();
    assert!(message.contains("last live admin key"), "{message}");
    assert!(
        message.contains("cpmem keys create --role admin"),
        "{message}"
    );
    assert_eq!(
        app.get("/v1/keys", Role::Admin).await.status(),
        200,
        "the admin key still works"
    );

    // With a second admin key the first one can go.
    let second = app
        .post_json(
            "/v1/keys",
            Role::Admin,
            &json!({"name": "admin-2", "role": "admin"}),
        )
        .await;
    assert_eq!(second.status(), 201);
    assert_eq!(revoke(&app, &only_admin).await.status(), 200);
}

#[tokio::test]
async fn an_admin_key_of_the_wrong_form_stops_the_start_with_how_to_make_one() {
    let app = spawn_app().await;
    for bad in ["cpmem_a", "hunter2hunter2"] {
        let error = spawn_replica(&app, &[("admin_key", bad)])
            .await
            .err()
            .unwrap_or_else(|| panic!("started with CPMEM_ADMIN_KEY={bad}"));
        let message = format!("{error:#}");
        assert!(message.contains("CPMEM_ADMIN_KEY"), "{message}");
        assert!(message.contains("cpmem keys create"), "{message}");
        assert!(!message.contains(bad), "the value is not echoed: {message}");
    }
    // The binary refuses too, with the message on stderr.
    let dir = tempfile::tempdir().unwrap();
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_cpmem"))
        .args(["serve", "--bind", "127.0.0.1:0", "--data-dir"])
        .arg(dir.path())
        .env("CPMEM_ADMIN_KEY", "hunter2hunter2")
        .env("CPMEM_STORE", "embedded")
        .env("CPMEM_LOG", "warn")
        .output()
        .expect("the cpmem binary runs");
    assert!(
        !output.status.success(),
        "cpmem serve started with a bad key"
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("cpmem keys create"), "{stderr}");
}

#[tokio::test]
async fn a_revoked_bootstrap_key_stays_revoked_after_a_restart_and_the_start_says_so() {
    let bootstrap = cpmem::auth::generate_secret();
    let app = spawn_app_with(&[("admin_key", bootstrap.as_str())]).await;
    let use_bootstrap = |app: &crate::helpers::TestApp| {
        app.client
            .get(format!("{}/v1/keys", app.base))
            .bearer_auth(&bootstrap)
            .send()
    };
    assert_eq!(use_bootstrap(&app).await.unwrap().status(), 200);
    let id = key_id(&app, "bootstrap-admin").await;
    assert_eq!(revoke(&app, &id).await.status(), 200);

    // A restart with the same CPMEM_ADMIN_KEY does not bring it back.
    let restarted = spawn_replica(&app, &[("admin_key", bootstrap.as_str())])
        .await
        .expect("starts");
    assert_eq!(use_bootstrap(&restarted).await.unwrap().status(), 401);
    assert_eq!(
        cpmem::auth::ensure_bootstrap_admin(app.store.as_ref(), &bootstrap)
            .await
            .unwrap(),
        cpmem::auth::Bootstrap::Revoked
    );
}

#[tokio::test]
async fn the_binary_logs_at_start_that_its_bootstrap_key_was_revoked() {
    use std::io::{BufRead, BufReader};

    let dir = tempfile::tempdir().unwrap();
    let bootstrap = cpmem::auth::generate_secret();
    {
        let store = cpmem::store::embedded::EmbeddedStore::open(dir.path()).unwrap();
        cpmem::auth::ensure_bootstrap_admin(&store, &bootstrap)
            .await
            .unwrap();
        let actor = cpmem::domain::Actor::cli();
        cpmem::auth::create_key(&store, "admin-2", Role::Admin, &actor)
            .await
            .unwrap();
        let keys = cpmem::store::KeyStore::list_keys(&store).await.unwrap();
        let first = keys.iter().find(|k| k.name == "bootstrap-admin").unwrap();
        cpmem::store::KeyStore::revoke_key(&store, first.id, &actor)
            .await
            .unwrap();
    }
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_cpmem"))
        .args(["serve", "--bind", "127.0.0.1:0", "--data-dir"])
        .arg(dir.path())
        .env("CPMEM_ADMIN_KEY", &bootstrap)
        .env("CPMEM_STORE", "embedded")
        .env("CPMEM_LOG", "info")
        .env("CPMEM_LOG_FORMAT", "text")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the cpmem binary starts");
    // Read the log up to the "listening" line; the warning comes before it.
    let stderr = child.stderr.take().unwrap();
    let lines = tokio::task::spawn_blocking(move || {
        let mut seen = Vec::new();
        for line in BufReader::new(stderr).lines() {
            let Ok(line) = line else { break };
            let done = line.contains("cpmem listening");
            seen.push(line);
            if done {
                break;
            }
        }
        seen
    });
    let lines = tokio::time::timeout(std::time::Duration::from_secs(60), lines).await;
    let _ = child.kill();
    let _ = child.wait();
    let lines = lines.expect("cpmem logged its start within 60 s").unwrap();
    let log = lines.join("\n");
    assert!(
        lines
            .iter()
            .any(|l| l.contains("CPMEM_ADMIN_KEY was revoked and stays revoked")),
        "{log}"
    );
    assert!(!log.contains(&bootstrap), "the key is never logged");
}

#[tokio::test]
async fn a_key_revoked_on_one_replica_stops_working_on_another_within_the_recheck_interval() {
    let fast = [("auth.recheck_secs", "1")];
    let one = spawn_app_with(&fast).await;
    let other = spawn_replica(&one, &fast).await.expect("second replica");
    let created: Value = one
        .post_json(
            "/v1/keys",
            Role::Admin,
            &json!({"name": "bot", "role": "robot"}),
        )
        .await
        .json()
        .await
        .unwrap();
    let secret = created["secret"].as_str().unwrap().to_owned();
    let tick = |app: &crate::helpers::TestApp| {
        app.client
            .post(format!("{}/v1/match", app.base))
            .bearer_auth(&secret)
            .json(&json!({"facts": []}))
            .send()
    };
    // Both replicas have verified (and cached) the key.
    assert_eq!(tick(&one).await.unwrap().status(), 200);
    assert_eq!(tick(&other).await.unwrap().status(), 200);

    let id = created["key"]["id"].as_str().unwrap();
    assert_eq!(revoke(&one, id).await.status(), 200);
    assert_eq!(
        tick(&one).await.unwrap().status(),
        401,
        "at once where revoked"
    );
    // The other replica asks the store again once its verification is a second old.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(3);
    let mut status = tick(&other).await.unwrap().status();
    while status == 200 && std::time::Instant::now() < deadline {
        tokio::time::sleep(std::time::Duration::from_millis(100)).await;
        status = tick(&other).await.unwrap().status();
    }
    assert_eq!(
        status, 401,
        "the revocation did not reach the other replica"
    );
}

#[tokio::test]
async fn the_audit_log_filters_by_actor_and_time_and_shows_an_edit_before_and_after() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let id = created["id"].as_str().unwrap();
    let patched = app
        .request(
            Method::PATCH,
            &format!("/v1/cps/{id}"),
            Some(Role::Operator),
        )
        .header("if-match", "1")
        .json(&json!({"name": "Clear the top, then the left", "round": 4}))
        .send()
        .await
        .unwrap();
    assert_eq!(patched.status(), 200);
    let disabled = app
        .post_json(
            &format!("/v1/cps/{id}/disable"),
            Role::Admin,
            &json!({"reason": "unsafe"}),
        )
        .await;
    assert_eq!(disabled.status(), 200);

    let audit = |query: Vec<(&'static str, String)>| {
        let app = &app;
        async move {
            let response = app
                .request(Method::GET, "/v1/audit", Some(Role::Operator))
                .query(&query)
                .send()
                .await
                .unwrap();
            assert_eq!(response.status(), 200);
            let page: Value = response.json().await.unwrap();
            page["items"].as_array().unwrap().clone()
        }
    };
    let target = || ("target", id.to_string());
    let actions = |items: &[Value]| -> Vec<String> {
        items
            .iter()
            .map(|e| e["action"].as_str().unwrap().to_owned())
            .collect()
    };
    let all = audit(vec![target()]).await;
    assert_eq!(actions(&all), ["cp.disable", "cp.update", "cp.create"]);
    let update = &all[1];
    assert_eq!(
        update["detail"],
        json!({
            "before": {"name": created["name"], "round": created["round"]},
            "after": {"name": "Clear the top, then the left", "round": 4},
        })
    );

    let by_operator = audit(vec![target(), ("actor", "test-operator".into())]).await;
    assert_eq!(actions(&by_operator), ["cp.update"]);
    let by_admin = audit(vec![target(), ("actor", "test-admin".into())]).await;
    assert_eq!(actions(&by_admin), ["cp.disable"]);

    let at = |entry: &Value| entry["at"].as_str().unwrap().to_owned();
    let since_update = audit(vec![target(), ("from", at(update))]).await;
    assert_eq!(actions(&since_update), ["cp.disable", "cp.update"]);
    let before_update = audit(vec![target(), ("to", at(update))]).await;
    assert_eq!(actions(&before_update), ["cp.create"]);
    let just_the_update = audit(vec![target(), ("from", at(update)), ("to", at(&all[0]))]).await;
    assert_eq!(actions(&just_the_update), ["cp.update"]);

    for (query, field) in [
        ("from=yesterday", "from"),
        ("to=2026-13-01T00:00:00Z", "to"),
        ("from=2026-01-02T00:00:00Z&to=2026-01-01T00:00:00Z", "to"),
        ("who=me", "who"),
    ] {
        let (status, _, named) =
            error_of(app.get(&format!("/v1/audit?{query}"), Role::Operator).await).await;
        assert_eq!((status, named.as_deref()), (422, Some(field)), "{query}");
    }
}
