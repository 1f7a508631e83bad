//! Client mistakes: each answers a 4xx JSON error that names the field, and none of them
//! leaves anything stored.

use cpmem::domain::Role;
use reqwest::Method;
use serde_json::{Value, json};

use crate::helpers::{TestApp, error_of, sample_cp, spawn_app};

/// `sample_cp()` with `edit` applied.
fn cp_with(edit: impl FnOnce(&mut Value)) -> Value {
    let mut cp = sample_cp();
    edit(&mut cp);
    cp
}

async fn post_raw(
    app: &TestApp,
    path: &str,
    content_type: &str,
    body: impl Into<reqwest::Body>,
) -> reqwest::Response {
    app.request(Method::POST, path, Some(Role::Admin))
        .header("content-type", content_type)
        .body(body)
        .send()
        .await
        .unwrap()
}

#[tokio::test]
async fn bad_cps_are_refused_with_the_field_named_and_nothing_stored() {
    let app = spawn_app().await;
    let long = "x".repeat(201);
    let cases: Vec<(&str, Value, &str)> = vec![
        (
            "wrong type",
            cp_with(|cp| cp["round"] = json!("three")),
            "round",
        ),
        (
            "negative harm",
            cp_with(|cp| cp["outcome"]["victim_harm"] = json!(-1)),
            "outcome.victim_harm",
        ),
        (
            "unknown top-level field",
            cp_with(|cp| cp["colour"] = json!("red")),
            "colour",
        ),
        (
            "unknown condition key",
            cp_with(|cp| cp["situation"][0]["weight"] = json!("heavy")),
            "situation[0]",
        ),
        (
            "unknown action key",
            cp_with(|cp| cp["steps"][0]["robot"]["speed"] = json!("fast")),
            "steps[0].robot",
        ),
        (
            "missing name",
            cp_with(|cp| {
                cp.as_object_mut().unwrap().remove("name");
            }),
            "name",
        ),
        (
            "blank name",
            cp_with(|cp| cp["name"] = json!("   ")),
            "name",
        ),
        (
            "oversized name",
            cp_with(|cp| cp["name"] = json!(long)),
            "name",
        ),
        (
            "oversized location",
            cp_with(|cp| cp["situation"][0]["location"] = json!(long)),
            "situation[0].location",
        ),
        (
            "empty situation",
            cp_with(|cp| cp["situation"] = json!([])),
            "situation",
        ),
        ("no steps", cp_with(|cp| cp["steps"] = json!([])), "steps"),
        (
            "six steps",
            cp_with(|cp| cp["steps"] = json!(vec![cp["steps"][0].clone(); 6])),
            "steps",
        ),
        (
            "seventeen conditions",
            cp_with(|cp| cp["situation"] = json!(vec![cp["situation"][0].clone(); 17])),
            "situation",
        ),
        ("round zero", cp_with(|cp| cp["round"] = json!(0)), "round"),
        (
            "empty action",
            cp_with(|cp| cp["steps"][0]["robot"] = json!({})),
            "steps[0].robot",
        ),
        ("a list instead of a CP", json!([sample_cp()]), ""),
    ];
    let mut wrong = Vec::new();
    for (label, body, field) in &cases {
        let response = app.post_json("/v1/cps", Role::Robot, body).await;
        if response.status().is_success() {
            wrong.push(format!("{label}: accepted"));
            continue;
        }
        let (status, code, named) = error_of(response).await;
        let field_ok = named.as_deref().unwrap_or("").starts_with(field);
        if !(400..500).contains(&status) || code != "validation_failed" || !field_ok {
            wrong.push(format!("{label}: {status} {code} field={named:?}, expected 422 validation_failed naming {field:?}"));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert_eq!(app.cp_count().await, 0, "no refused CP was stored");
}

#[tokio::test]
async fn malformed_json_wrong_media_type_and_huge_bodies_are_refused() {
    let app = spawn_app().await;
    let (status, code, _) =
        error_of(post_raw(&app, "/v1/cps", "application/json", "{\"name\": ").await).await;
    assert_eq!((status, code.as_str()), (400, "invalid_json"));

    let (status, code, _) =
        error_of(post_raw(&app, "/v1/cps", "text/plain", sample_cp().to_string()).await).await;
    assert_eq!((status, code.as_str()), (415, "unsupported_media_type"));

    let mut big = sample_cp();
    big["name"] = json!("y".repeat(2 * 1024 * 1024));
    let (status, code, _) =
        error_of(post_raw(&app, "/v1/cps", "application/json", big.to_string()).await).await;
    assert_eq!((status, code.as_str()), (413, "payload_too_large"));

    let huge_import = format!("[{}]", vec![sample_cp().to_string(); 4000].join(","));
    assert!(huge_import.len() > 1024 * 1024);
    let (status, code, _) =
        error_of(post_raw(&app, "/v1/import", "application/json", huge_import).await).await;
    assert_eq!((status, code.as_str()), (413, "payload_too_large"));

    assert_eq!(app.cp_count().await, 0);
}

#[tokio::test]
async fn bad_ids_cursors_and_limits_name_the_parameter() {
    let app = spawn_app().await;
    let (status, _, field) = error_of(app.get("/v1/cps/not-a-uuid", Role::Operator).await).await;
    assert_eq!((status, field.as_deref()), (422, Some("id")));

    let (status, _, field) =
        error_of(app.get("/v1/cps?cursor=%%%garbage", Role::Operator).await).await;
    assert_eq!((status, field.as_deref()), (422, Some("cursor")));

    let (status, _, field) = error_of(
        app.get("/v1/cps?cursor=bm90LWEtY3Vyc29y", Role::Operator)
            .await,
    )
    .await;
    assert_eq!((status, field.as_deref()), (422, Some("cursor")));

    let (status, _, field) = error_of(app.get("/v1/cps?limit=many", Role::Operator).await).await;
    assert_eq!((status, field.as_deref()), (422, Some("limit")));

    let (status, _, field) =
        error_of(app.get("/v1/cps?status=sleeping", Role::Operator).await).await;
    assert_eq!((status, field.as_deref()), (422, Some("status")));

    let (status, code, _) = error_of(
        app.get(&format!("/v1/cps/{}", uuid::Uuid::new_v4()), Role::Operator)
            .await,
    )
    .await;
    assert_eq!((status, code.as_str()), (404, "not_found"));
}

#[tokio::test]
async fn a_bad_patch_or_status_change_leaves_the_cp_as_it_was() {
    let app = spawn_app().await;
    let created = app.create_cp(&sample_cp()).await;
    let path = format!("/v1/cps/{}", created["id"].as_str().unwrap());

    let patch = |body: Value, if_match: Option<&'static str>| {
        let mut request = app
            .request(Method::PATCH, &path, Some(Role::Operator))
            .json(&body);
        if let Some(version) = if_match {
            request = request.header("if-match", version);
        }
        request.send()
    };
    let (status, code, _) = error_of(patch(json!({"name": "New"}), None).await.unwrap()).await;
    assert_eq!((status, code.as_str()), (428, "if_match_required"));
    let (status, _, field) =
        error_of(patch(json!({"name": "New"}), Some("one")).await.unwrap()).await;
    assert_eq!((status, field.as_deref()), (422, Some("If-Match")));
    let (status, _, field) = error_of(
        patch(
            json!({"steps": vec![sample_cp()["steps"][0].clone(); 6]}),
            Some("1"),
        )
        .await
        .unwrap(),
    )
    .await;
    assert_eq!((status, field.as_deref()), (422, Some("steps")));
    let (status, _, field) =
        error_of(patch(json!({"situation": null}), Some("1")).await.unwrap()).await;
    assert_eq!((status, field.as_deref()), (422, Some("situation")));
    let (status, _, field) = error_of(patch(json!({"version": 7}), Some("1")).await.unwrap()).await;
    assert_eq!((status, field.as_deref()), (422, Some("version")));

    let (status, _, field) = error_of(
        app.post_json(&format!("{path}/disable"), Role::Operator, &json!({}))
            .await,
    )
    .await;
    assert_eq!((status, field.as_deref()), (422, Some("reason")));

    let read: Value = app.get_json(&path, Role::Operator).await;
    assert_eq!(read, created, "nothing changed");
}

#[tokio::test]
async fn bad_key_requests_are_refused() {
    let app = spawn_app().await;
    let (status, _, field) = error_of(
        app.post_json(
            "/v1/keys",
            Role::Admin,
            &json!({"name": "x", "role": "superuser"}),
        )
        .await,
    )
    .await;
    assert_eq!((status, field.as_deref()), (422, Some("role")));
    let (status, _, field) = error_of(
        app.post_json("/v1/keys", Role::Admin, &json!({"role": "robot"}))
            .await,
    )
    .await;
    assert_eq!((status, field.as_deref()), (422, Some("name")));
    let response = app
        .request(
            Method::DELETE,
            &format!("/v1/keys/{}", uuid::Uuid::new_v4()),
            Some(Role::Admin),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(error_of(response).await.0, 404);
}

/// The contract's integers are 32-bit signed (JanusGraph's `Integer`): both stores refuse
/// a `round` or `cp_num` past 2^31-1 with a 422 naming it, and store the largest one.
#[tokio::test]
async fn round_and_cp_num_past_the_contracts_integer_range_are_refused() {
    let app = spawn_app().await;
    let too_big = [2_147_483_648_u64, 4_294_967_295];
    for value in too_big {
        for field in ["round", "cp_num"] {
            let body = cp_with(|cp| cp[field] = json!(value));
            let (status, code, named) =
                error_of(app.post_json("/v1/cps", Role::Robot, &body).await).await;
            assert_eq!(
                (status, code.as_str(), named.as_deref()),
                (422, "validation_failed", Some(field)),
                "{field} = {value}"
            );
        }
        let study = json!({
            "cp_name": "Free the victim", "participant": 4081, "round_num": value,
            "situation": [[{"type": "object", "content": "Large rock"}]],
            "RobotAction": [[{"type": "action", "content": "Pick up <object> in <location>"}]]
        });
        let (status, _, named) =
            error_of(app.post_json("/v1/cps", Role::Robot, &study).await).await;
        assert_eq!(
            (status, named.as_deref()),
            (422, Some("round_num")),
            "study shape"
        );
        let episode = json!({"participant": 4081, "round": value});
        let (status, _, named) =
            error_of(app.post_json("/v1/episodes", Role::Robot, &episode).await).await;
        assert_eq!((status, named.as_deref()), (422, Some("round")), "episode");
        for filter in ["round", "cp_num"] {
            for listing in ["/v1/cps", "/v1/cps/count"] {
                let (status, _, named) = error_of(
                    app.get(&format!("{listing}?{filter}={value}"), Role::Operator)
                        .await,
                )
                .await;
                assert_eq!(
                    (status, named.as_deref()),
                    (422, Some(filter)),
                    "{listing} filter"
                );
            }
        }
    }
    assert_eq!(app.cp_count().await, 0, "nothing stored");

    // The largest value is stored and found again, on either store.
    let max = 2_147_483_647_u64;
    let created = app
        .create_cp(&cp_with(|cp| {
            cp["round"] = json!(max);
            cp["cp_num"] = json!(max);
        }))
        .await;
    assert_eq!(
        (created["round"].as_u64(), created["cp_num"].as_u64()),
        (Some(max), Some(max))
    );
    let found: Value = app
        .get_json(&format!("/v1/cps?cp_num={max}&round={max}"), Role::Operator)
        .await;
    assert_eq!(found["items"].as_array().map(Vec::len), Some(1), "{found}");

    let path = format!("/v1/cps/{}", created["id"].as_str().unwrap());
    let response = app
        .request(Method::PATCH, &path, Some(Role::Operator))
        .header("if-match", created["version"].to_string())
        .json(&json!({"round": too_big[0]}))
        .send()
        .await
        .unwrap();
    let (status, _, named) = error_of(response).await;
    assert_eq!((status, named.as_deref()), (422, Some("round")), "patch");
}

/// JSON has one number type, and JSON Schema's `integer` includes `3.0`: an integral float is
/// the integer, in a CP and in an episode; a fractional one is still refused, naming the field.
#[tokio::test]
async fn an_integral_float_is_an_integer_and_a_fraction_is_refused() {
    let app = spawn_app().await;
    let created = app
        .create_cp(&cp_with(|cp| {
            cp["round"] = json!(3.0);
            cp["cp_num"] = json!(1e3);
        }))
        .await;
    assert_eq!(
        (created["round"].as_u64(), created["cp_num"].as_u64()),
        (Some(3), Some(1000))
    );
    let response = app
        .post_json(
            "/v1/episodes",
            Role::Robot,
            &json!({"participant": 4081.0, "round": 2.0}),
        )
        .await;
    assert_eq!(response.status(), 201);

    let (status, _, named) = error_of(
        app.post_json(
            "/v1/episodes",
            Role::Robot,
            &json!({"participant": 4081, "round": 2.5}),
        )
        .await,
    )
    .await;
    assert_eq!((status, named.as_deref()), (422, Some("round")), "episode");
    let (status, _, named) = error_of(
        app.post_json(
            "/v1/cps",
            Role::Robot,
            &cp_with(|cp| cp["round"] = json!(2.5)),
        )
        .await,
    )
    .await;
    assert_eq!((status, named.as_deref()), (422, Some("round")), "cp");
    assert_eq!(app.cp_count().await, 1, "only the integral one stored");
}

/// A fact's key holds a term: `null` is refused, naming it, as the spec says.
#[tokio::test]
async fn a_null_fact_term_is_refused_naming_it() {
    let app = spawn_app().await;
    for key in ["object", "location", "actor"] {
        let mut fact = json!({"actor": "Robot"});
        fact[key] = Value::Null;
        let body = json!({"facts": [fact]});
        let (status, _, named) =
            error_of(app.post_json("/v1/match", Role::Robot, &body).await).await;
        let field = format!("facts[0].{key}");
        assert_eq!(
            (status, named.as_deref()),
            (422, Some(field.as_str())),
            "{key}"
        );
    }
}
