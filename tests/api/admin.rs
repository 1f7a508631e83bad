//! API keys over HTTP, and the audit log of operator and admin changes.

use cpmem::domain::Role;
use reqwest::Method;
use serde_json::{Value, json};

use crate::helpers::{sample_cp, spawn_app};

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
