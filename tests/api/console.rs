//! The operator console's pages and its one JSON route, `GET /v1/cps/count`. The pages
//! themselves are tested in a real browser by scripts/console-test.sh.

use cpmem::domain::Role;
use reqwest::Method;
use serde_json::{Value, json};

use crate::helpers::{error_of, spawn_app};

async fn count(app: &crate::helpers::TestApp, query: &str) -> u64 {
    let response = app
        .get(&format!("/v1/cps/count{query}"), Role::Operator)
        .await;
    assert_eq!(response.status(), 200);
    let body: Value = response.json().await.unwrap();
    body["count"].as_u64().expect("count")
}

#[tokio::test]
async fn the_count_follows_the_list_filters() {
    let app = spawn_app().await;
    app.import_study().await;
    assert_eq!(count(&app, "").await, 209);

    let listed: Value = app
        .get_json("/v1/cps?participant=4081&limit=500", Role::Operator)
        .await;
    let n = listed["items"].as_array().unwrap().len() as u64;
    assert!(n > 0);
    assert_eq!(count(&app, "?participant=4081").await, n);
    let listed: Value = app
        .get_json("/v1/cps?q=rock&round=3&limit=500", Role::Operator)
        .await;
    let n = listed["items"].as_array().unwrap().len() as u64;
    assert_eq!(count(&app, "?q=rock&round=3").await, n);

    assert_eq!(count(&app, "?status=disabled").await, 0);
    let first = &app
        .get_json::<Value>("/v1/cps?limit=1", Role::Operator)
        .await["items"][0];
    let disabled = app
        .post_json(
            &format!("/v1/cps/{}/disable", first["id"].as_str().unwrap()),
            Role::Operator,
            &json!({"reason": "count test"}),
        )
        .await;
    assert_eq!(disabled.status(), 200);
    assert_eq!(count(&app, "?status=disabled").await, 1);
    assert_eq!(count(&app, "?status=active").await, 208);
}

#[tokio::test]
async fn a_bad_count_filter_is_a_422_naming_it() {
    let app = spawn_app().await;
    let (status, code, field) =
        error_of(app.get("/v1/cps/count?round=x", Role::Operator).await).await;
    assert_eq!(
        (status, code.as_str(), field.as_deref()),
        (422, "validation_failed", Some("round"))
    );
    let (status, _, field) =
        error_of(app.get("/v1/cps/count?cursor=abc", Role::Operator).await).await;
    assert_eq!((status, field.as_deref()), (422, Some("cursor")));
}

#[tokio::test]
async fn console_pages_are_served_with_a_strict_csp_and_no_inline_script() {
    let app = spawn_app().await;
    for path in [
        "/console/",
        "/console/cps/7f0c0000-0000-4000-8000-000000000000",
        "/console/training",
    ] {
        let response = app.request(Method::GET, path, None).send().await.unwrap();
        assert_eq!(response.status(), 200, "{path}");
        let headers = response.headers().clone();
        assert!(
            headers["content-type"]
                .to_str()
                .unwrap()
                .starts_with("text/html")
        );
        let csp = headers["content-security-policy"].to_str().unwrap();
        assert!(csp.contains("script-src 'self'"), "{csp}");
        assert!(
            !csp.contains("unsafe-inline") && !csp.contains("unsafe-eval"),
            "{csp}"
        );
        assert_eq!(headers["x-content-type-options"], "nosniff");
        let page = response.text().await.unwrap();
        assert!(page.contains(r#"<script type="module" src="/console/assets/app.js">"#));
        assert!(!page.contains("<script>"), "inline script in {path}");
    }
    let redirected = app
        .request(Method::GET, "/console", None)
        .send()
        .await
        .unwrap();
    assert_eq!(redirected.url().path(), "/console/");

    let script = app
        .request(Method::GET, "/console/assets/app.js", None)
        .send()
        .await
        .unwrap();
    assert_eq!(script.status(), 200);
    assert!(
        script.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/javascript")
    );
    // The key lives in the page's memory only.
    let source = script.text().await.unwrap();
    assert!(!source.contains("localStorage") && !source.contains("sessionStorage"));

    let (status, code, _) = error_of(
        app.request(Method::GET, "/console/assets/nope.js", None)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!((status, code.as_str()), (404, "not_found"));
}
