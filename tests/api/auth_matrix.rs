//! Every route × {no key, robot, operator, admin}: 401 without a key, 403 for a role below
//! the route's, and the route's own success status for every role at or above it.

use cpmem::domain::Role;
use reqwest::{Method, StatusCode};
use serde_json::{Value, json};

use crate::helpers::{TestApp, sample_cp, spawn_app};

/// One route of the API: what it needs and what it answers when allowed.
pub struct Route {
    pub method: Method,
    /// The path as the router and the OpenAPI document spell it.
    pub template: &'static str,
    /// `None` for the open routes.
    pub min_role: Option<Role>,
    pub success: u16,
}

const fn route(
    method: Method,
    template: &'static str,
    min_role: Option<Role>,
    success: u16,
) -> Route {
    Route {
        method,
        template,
        min_role,
        success,
    }
}

/// Every route the service serves. The OpenAPI test checks the document against this list.
pub fn routes() -> Vec<Route> {
    use Role::{Admin, Operator, Robot};
    vec![
        route(Method::GET, "/health", None, 200),
        route(Method::GET, "/ready", None, 200),
        route(Method::GET, "/metrics", None, 200),
        route(Method::POST, "/v1/cps", Some(Robot), 201),
        route(Method::GET, "/v1/cps", Some(Operator), 200),
        route(Method::GET, "/v1/cps/count", Some(Operator), 200),
        // Robots read the CPs they can match (this one is active).
        route(Method::GET, "/v1/cps/{id}", Some(Robot), 200),
        route(Method::PATCH, "/v1/cps/{id}", Some(Operator), 200),
        route(Method::DELETE, "/v1/cps/{id}", Some(Admin), 204),
        route(Method::POST, "/v1/cps/{id}/disable", Some(Operator), 200),
        route(Method::POST, "/v1/cps/{id}/enable", Some(Operator), 200),
        route(Method::GET, "/v1/audit", Some(Operator), 200),
        route(Method::GET, "/v1/keys", Some(Admin), 200),
        route(Method::POST, "/v1/keys", Some(Admin), 201),
        route(Method::DELETE, "/v1/keys/{id}", Some(Admin), 200),
        route(Method::POST, "/v1/import", Some(Admin), 200),
        // Training routes are checked with a bad override or an unknown run: the allowed
        // roles get past auth to the handler's 4xx; the training tests cover success.
        route(Method::POST, "/v1/training-runs", Some(Operator), 422),
        route(Method::GET, "/v1/training-runs", Some(Operator), 200),
        route(Method::GET, "/v1/training-runs/{id}", Some(Operator), 404),
        route(
            Method::GET,
            "/v1/training-runs/{id}/plots/{name}",
            Some(Operator),
            404,
        ),
        route(
            Method::POST,
            "/v1/training-runs/{id}/cancel",
            Some(Operator),
            404,
        ),
        route(
            Method::POST,
            "/v1/training-runs/{id}/activate",
            Some(Operator),
            404,
        ),
        route(
            Method::POST,
            "/v1/training-runs/{id}/reject",
            Some(Operator),
            404,
        ),
        route(Method::GET, "/v1/selection", Some(Operator), 200),
        route(Method::GET, "/v1/cps/{id}/similar", Some(Operator), 404),
        route(Method::POST, "/v1/episodes", Some(Robot), 201),
        route(Method::POST, "/v1/episodes/{id}/match", Some(Robot), 200),
        route(Method::POST, "/v1/match", Some(Robot), 200),
        route(Method::POST, "/v1/episodes/{id}/reward", Some(Robot), 200),
        route(Method::POST, "/v1/episodes/{id}/cps", Some(Robot), 201),
        route(Method::POST, "/v1/episodes/{id}/outcome", Some(Robot), 200),
        route(Method::GET, "/v1/preload", Some(Operator), 200),
        route(Method::PUT, "/v1/preload", Some(Operator), 200),
        route(Method::GET, "/v1/study/rounds", Some(Operator), 200),
        route(Method::POST, "/v1/import-outcomes", Some(Admin), 200),
    ]
}

/// A request that succeeds on `route` for an allowed caller: fresh fixtures each time, so
/// a delete or revoke in one cell cannot spoil the next.
async fn valid_request(app: &TestApp, route: &Route) -> (String, Option<Value>, Option<String>) {
    let mut body = match (route.method.as_str(), route.template) {
        ("POST", "/v1/cps") => Some(sample_cp()),
        ("PATCH", _) => Some(json!({"name": "Renamed"})),
        ("POST", "/v1/cps/{id}/disable" | "/v1/cps/{id}/enable") => {
            Some(json!({"reason": "matrix"}))
        }
        ("POST", "/v1/keys") => Some(json!({"name": "matrix", "role": "robot"})),
        ("POST", "/v1/import") => Some(json!([])),
        ("POST", "/v1/training-runs") => Some(json!({"epochs": 0})),
        ("POST", "/v1/training-runs/{id}/reject") => Some(json!({"reason": "matrix"})),
        ("POST", "/v1/episodes") => Some(json!({"participant": "1", "round": 1})),
        ("POST", "/v1/match" | "/v1/episodes/{id}/match") => Some(json!({"facts": []})),
        ("POST", "/v1/episodes/{id}/cps") => Some(sample_cp()),
        ("POST", "/v1/episodes/{id}/outcome") => Some(json!({
            "time_elapsed": 1000, "remaining_rocks": 0, "victim_harm": 0, "success": true
        })),
        ("PUT", "/v1/preload") => Some(json!({"cps": []})),
        _ => None,
    };
    let mut if_match = None;
    let path = if route.template.contains("{id}") {
        let id = if route.template.starts_with("/v1/training-runs")
            || route.template.ends_with("/similar")
        {
            uuid::Uuid::new_v4().to_string()
        } else if route.template.starts_with("/v1/episodes") {
            let opened = app
                .post_json(
                    "/v1/episodes",
                    Role::Robot,
                    &json!({"participant": "1", "round": 1}),
                )
                .await;
            assert_eq!(opened.status(), 201);
            if route.template.ends_with("/reward") {
                let cp = app.create_cp(&sample_cp()).await;
                body = Some(json!({
                    "cp": cp["id"],
                    "state": {"progress_quartile": 1, "contributed_more": "human", "human_standing_still": false},
                    "reward": 1.0
                }));
            }
            let opened: Value = opened.json().await.unwrap();
            opened["id"].as_str().unwrap().to_owned()
        } else if route.template.starts_with("/v1/keys") {
            let created = app
                .post_json(
                    "/v1/keys",
                    Role::Admin,
                    &json!({"name": "victim", "role": "robot"}),
                )
                .await;
            let created: Value = created.json().await.unwrap();
            created["key"]["id"].as_str().unwrap().to_owned()
        } else {
            let cp = app.create_cp(&sample_cp()).await;
            if route.template.ends_with("/enable") {
                let disabled = app
                    .post_json(
                        &format!("/v1/cps/{}/disable", cp["id"].as_str().unwrap()),
                        Role::Operator,
                        &json!({"reason": "setup"}),
                    )
                    .await;
                assert_eq!(disabled.status(), 200);
            }
            if_match = Some("1".to_owned());
            cp["id"].as_str().unwrap().to_owned()
        };
        route
            .template
            .replace("{id}", &id)
            .replace("{name}", "loss.svg")
    } else {
        route.template.to_owned()
    };
    let if_match = if route.method == Method::PATCH {
        if_match
    } else {
        None
    };
    (path, body, if_match)
}

#[tokio::test]
async fn each_route_answers_each_role_as_intended() {
    let app = spawn_app().await;
    let callers = [
        None,
        Some(Role::Robot),
        Some(Role::Operator),
        Some(Role::Admin),
    ];
    let mut wrong = Vec::new();
    for route in routes() {
        for caller in callers {
            let (path, body, if_match) = valid_request(&app, &route).await;
            let mut request = app.request(route.method.clone(), &path, caller);
            if route.template == "/v1/import-outcomes" {
                // The one route that reads CSV: an empty table with the needed columns.
                request = request.header("content-type", "text/csv").body(
                    "Participant,Condition,Roundnr,corrected_tick,remaining_rocks,victim_harm,success\n",
                );
            } else if let Some(body) = &body {
                request = request.json(body);
            }
            if let Some(version) = if_match {
                request = request.header("if-match", version);
            }
            let response = request.send().await.unwrap();
            let status = response.status();
            let expected = match (route.min_role, caller) {
                (None, _) => route.success,
                (Some(_), None) => 401,
                (Some(min), Some(role)) if role < min => 403,
                (Some(_), Some(_)) => route.success,
            };
            if status != StatusCode::from_u16(expected).unwrap() {
                // The body says why (a store error's message), for a failure seen only in CI.
                let body = response.text().await.unwrap_or_default();
                wrong.push(format!(
                    "{} {} as {caller:?}: {status}, expected {expected}: {body:.300}",
                    route.method, route.template
                ));
            }
        }
    }
    assert!(
        wrong.is_empty(),
        "role matrix violations:\n{}",
        wrong.join("\n")
    );
}

#[tokio::test]
async fn a_malformed_or_unknown_key_is_401() {
    let app = spawn_app().await;
    for header in [
        "Bearer nonsense",
        "Bearer cpmem_AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA",
        "Basic Zm9vOmJhcg==",
        "Bearer",
    ] {
        let response = app
            .request(Method::GET, "/v1/cps", None)
            .header("authorization", header)
            .send()
            .await
            .unwrap();
        assert_eq!(response.status(), 401, "{header}");
        let body: Value = response.json().await.unwrap();
        assert_eq!(body["error"]["code"], "unauthorized");
    }
}
