//! `openapi.yaml` is generated from the code; this keeps the committed file, the generator
//! and the router's route list in step.

use std::collections::BTreeSet;

use crate::auth_matrix::routes;

fn committed() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
        .expect("openapi.yaml at the repository root")
}

#[test]
fn the_committed_document_is_the_generated_one() {
    assert!(
        committed() == cpmem::api::openapi::yaml(),
        "openapi.yaml is stale: run `cargo run -- openapi --output openapi.yaml`"
    );
}

#[test]
fn every_route_is_documented_and_every_documented_route_exists() {
    let doc: serde_json::Value = serde_json::to_value(cpmem::api::openapi::document()).unwrap();
    assert_eq!(doc["openapi"].as_str().map(|v| &v[..3]), Some("3.1"));
    let mut documented = BTreeSet::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item.as_object().unwrap().keys() {
            if ["get", "post", "put", "patch", "delete"].contains(&method.as_str()) {
                documented.insert(format!("{} {path}", method.to_uppercase()));
            }
        }
    }
    let served: BTreeSet<String> = routes()
        .iter()
        .map(|r| format!("{} {}", r.method, r.template))
        .collect();
    let undocumented: Vec<_> = served.difference(&documented).collect();
    let phantom: Vec<_> = documented.difference(&served).collect();
    assert!(
        undocumented.is_empty() && phantom.is_empty(),
        "undocumented: {undocumented:?}; documented but not served: {phantom:?}"
    );
}

#[test]
fn every_operation_documents_its_errors() {
    let doc: serde_json::Value = serde_json::to_value(cpmem::api::openapi::document()).unwrap();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let responses = op["responses"].as_object().unwrap();
            assert!(
                responses.keys().any(|s| s.starts_with('2')),
                "{method} {path} documents a success"
            );
            if op.get("security").is_some() {
                assert!(
                    responses.contains_key("401") && responses.contains_key("403"),
                    "{method} {path} documents 401 and 403"
                );
            }
        }
    }
}

/// Every string and integer limit the spec states, with the path that states it.
fn limits(value: &serde_json::Value, path: &str, found: &mut Vec<(String, String, i64)>) {
    match value {
        serde_json::Value::Object(map) => {
            for (key, child) in map {
                if ["minLength", "maxLength", "minimum", "maximum"].contains(&key.as_str()) {
                    if let Some(n) = child.as_i64() {
                        found.push((path.to_owned(), key.clone(), n));
                    }
                }
                limits(child, &format!("{path}/{key}"), found);
            }
        }
        serde_json::Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                limits(child, &format!("{path}/{i}"), found);
            }
        }
        _ => {}
    }
}

/// Integer limits are written as literals in the schema attributes (utoipa takes no
/// constants there), so this holds them to the ones the validation enforces; text fields
/// all refer to the one `Text` schema, built from the parser's own constants.
#[test]
fn the_documented_text_and_integer_limits_are_the_enforced_ones() {
    let doc: serde_json::Value = serde_json::to_value(cpmem::api::openapi::document()).unwrap();
    let schemas = &doc["components"]["schemas"];
    let text = &schemas["Text"];
    assert_eq!(text["maxLength"], cpmem::domain::MAX_TEXT_CHARS);
    assert_eq!(text["minLength"], 1);
    assert_eq!(text["pattern"], cpmem::domain::TEXT_PATTERN);
    let text_fields = serde_json::to_string(schemas)
        .unwrap()
        .matches("#/components/schemas/Text\"")
        .count();
    assert!(text_fields >= 20, "only {text_fields} fields refer to Text");

    let mut found = Vec::new();
    limits(schemas, "", &mut found);
    let integer_range = |(path, key, _): &&(String, String, i64)| {
        key == "maximum"
            && (path.ends_with("/round")
                || path.ends_with("/round_num")
                || path.ends_with("/cp_num"))
    };
    for (path, key, n) in found.iter().filter(integer_range) {
        assert_eq!(*n, i64::from(cpmem::domain::MAX_INTEGER), "{key} at {path}");
    }
    for schema in [
        "PatternInput",
        "PatternContent",
        "StudyPattern",
        "OpenEpisode",
    ] {
        assert!(
            found
                .iter()
                .filter(integer_range)
                .any(|(p, _, _)| p.starts_with(&format!("/{schema}/"))),
            "{schema} states its integer range"
        );
    }
}
