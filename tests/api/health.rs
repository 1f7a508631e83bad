//! The open routes, request ids, and JSON answers for paths and methods that do not exist.

use cpmem::domain::Role;
use reqwest::Method;
use serde_json::Value;

use crate::helpers::{error_of, sample_cp, spawn_app};

#[tokio::test]
async fn health_and_ready_answer_without_a_key() {
    let app = spawn_app().await;
    let health: Value = app
        .request(Method::GET, "/health", None)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(health["status"], "ok");
    let response = app
        .request(Method::GET, "/ready", None)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    let ready: Value = response.json().await.unwrap();
    assert_eq!(ready["status"], "ready");
    assert_eq!(ready["store"], app.store.backend());
}

#[tokio::test]
async fn metrics_count_requests_by_route_and_status() {
    let app = spawn_app().await;
    app.create_cp(&sample_cp()).await;
    let response = app
        .request(Method::GET, "/metrics", None)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    assert!(
        response.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/plain")
    );
    let text = response.text().await.unwrap();
    let line = text
        .lines()
        .find(|l| {
            l.starts_with("cpmem_http_requests_total{")
                && l.contains("path=\"/v1/cps\"")
                && l.contains("status=\"201\"")
        })
        .unwrap_or_else(|| panic!("no counter for POST /v1/cps in:\n{text}"));
    let count: f64 = line.rsplit(' ').next().unwrap().parse().unwrap();
    assert!(count >= 1.0, "{line}");
    assert!(
        text.contains("cpmem_http_request_duration_seconds"),
        "latency histogram exported"
    );
}

#[tokio::test]
async fn every_response_carries_a_request_id_and_a_given_one_is_kept() {
    let app = spawn_app().await;
    for (method, path, role) in [
        (Method::GET, "/health", None),
        (Method::GET, "/v1/cps", Some(Role::Operator)),
        (Method::GET, "/v1/cps", None),
        (Method::GET, "/no/such/route", None),
    ] {
        let response = app.request(method, path, role).send().await.unwrap();
        let id = response
            .headers()
            .get("x-request-id")
            .unwrap_or_else(|| panic!("{path} has no request id"));
        assert!(
            uuid::Uuid::parse_str(id.to_str().unwrap()).is_ok(),
            "{path}: {id:?}"
        );
    }
    let response = app
        .request(Method::GET, "/health", None)
        .header("x-request-id", "trace-me-42")
        .send()
        .await
        .unwrap();
    assert_eq!(response.headers()["x-request-id"], "trace-me-42");
}

#[tokio::test]
async fn unknown_routes_and_methods_answer_json_errors() {
    let app = spawn_app().await;
    let (status, code, _) = error_of(
        app.request(Method::GET, "/v1/nothing", None)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!((status, code.as_str()), (404, "not_found"));
    let (status, _, _) = error_of(
        app.request(Method::PUT, "/health", None)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(status, 405);
}
