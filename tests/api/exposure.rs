//! What the service shows and to whom: security headers, CORS and `OPTIONS`, `/metrics`
//! access, and error messages that speak of the API rather than of its implementation.

use cpmem::domain::Role;
use reqwest::Method;
use serde_json::json;

use crate::helpers::{error_of, spawn_app, spawn_app_with};

const ORIGIN: &str = "https://console.example.org";

#[tokio::test]
async fn every_answer_says_nosniff() {
    let app = spawn_app().await;
    for (method, path, role) in [
        (Method::GET, "/health", None),
        (Method::GET, "/metrics", None),
        (Method::GET, "/v1/cps", Some(Role::Operator)),
        (Method::GET, "/v1/cps", None),
        (Method::GET, "/no/such/route", None),
        (Method::PUT, "/health", None),
    ] {
        let response = app.request(method, path, role).send().await.unwrap();
        assert_eq!(
            response
                .headers()
                .get("x-content-type-options")
                .map(|v| v.to_str().unwrap()),
            Some("nosniff"),
            "{path}"
        );
    }
}

#[tokio::test]
async fn with_cors_off_a_preflight_is_answered_without_allowing_the_origin() {
    let app = spawn_app().await;
    let response = app
        .request(Method::OPTIONS, "/v1/cps", None)
        .header("origin", ORIGIN)
        .header("access-control-request-method", "POST")
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 204);
    assert_eq!(response.headers()["x-content-type-options"], "nosniff");
    assert!(response.headers().contains_key("x-request-id"));
    let allow = response.headers()["allow"].to_str().unwrap().to_owned();
    for method in ["GET", "POST", "OPTIONS"] {
        assert!(allow.contains(method), "Allow: {allow}");
    }
    assert!(
        response
            .headers()
            .get("access-control-allow-origin")
            .is_none()
    );
    // A method the route does not take is still a 405, now saying so.
    let (status, code, _) = error_of(
        app.request(Method::PUT, "/health", None)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!((status, code.as_str()), (405, "method_not_allowed"));
}

#[tokio::test]
async fn configured_origins_get_cors_answers_and_others_do_not() {
    let app = spawn_app_with(&[("cors.allowed_origins", ORIGIN)]).await;
    let response = app
        .request(Method::OPTIONS, "/v1/cps/1", None)
        .header("origin", ORIGIN)
        .header("access-control-request-method", "PATCH")
        .header("access-control-request-headers", "authorization, if-match")
        .send()
        .await
        .unwrap();
    assert!(response.status().is_success(), "{}", response.status());
    let headers = response.headers();
    assert_eq!(headers["access-control-allow-origin"], ORIGIN);
    let methods = headers["access-control-allow-methods"].to_str().unwrap();
    assert!(methods.contains("PATCH"), "{methods}");
    let allowed = headers["access-control-allow-headers"]
        .to_str()
        .unwrap()
        .to_ascii_lowercase();
    assert!(
        allowed.contains("authorization") && allowed.contains("if-match"),
        "{allowed}"
    );

    let response = app
        .request(Method::GET, "/v1/cps", Some(Role::Operator))
        .header("origin", ORIGIN)
        .send()
        .await
        .unwrap();
    assert_eq!(response.status(), 200);
    assert_eq!(response.headers()["access-control-allow-origin"], ORIGIN);
    let exposed = response.headers()["access-control-expose-headers"]
        .to_str()
        .unwrap()
        .to_ascii_lowercase();
    assert!(
        exposed.contains("etag") && exposed.contains("retry-after"),
        "{exposed}"
    );

    let response = app
        .request(Method::GET, "/v1/cps", Some(Role::Operator))
        .header("origin", "https://elsewhere.example.org")
        .send()
        .await
        .unwrap();
    assert!(
        response
            .headers()
            .get("access-control-allow-origin")
            .is_none()
    );
}

#[tokio::test]
async fn metrics_behind_a_key_answer_401_without_one_and_200_with_any_role() {
    let app = spawn_app_with(&[("metrics.access", "key")]).await;
    let (status, code, _) = error_of(
        app.request(Method::GET, "/metrics", None)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!((status, code.as_str()), (401, "unauthorized"));
    let response = app.get("/metrics", Role::Robot).await;
    assert_eq!(response.status(), 200);
    assert!(
        response
            .text()
            .await
            .unwrap()
            .contains("cpmem_http_requests_total")
    );
}

#[tokio::test]
async fn error_messages_name_no_rust_types() {
    let app = spawn_app().await;
    let cases = [
        ("/v1/episodes", json!({"participant": [1], "round": 1})),
        ("/v1/episodes", json!({"participant": "4081", "round": -1})),
        ("/v1/cps", json!({"name": "x", "situation": 5, "steps": []})),
        (
            "/v1/cps",
            json!({"name": "x", "situation": [5], "steps": []}),
        ),
        ("/v1/match", json!({"facts": [{"object": 5}]})),
    ];
    for (path, body) in cases {
        let response = app.post_json(path, Role::Robot, &body).await;
        let status = response.status();
        let text = response.text().await.unwrap();
        assert!(status.is_client_error(), "{path} {body}: {status}");
        for rust in [
            "untagged", "struct ", "enum ", "Input", "u32", "u64", "usize", "i64", "f64", "Vec<",
            "Option<", "::", ".rs",
        ] {
            assert!(!text.contains(rust), "{path} {body} answered {text}");
        }
    }
}
