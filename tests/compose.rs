//! docker-compose.yml cannot run here (no Docker); this keeps it well-formed and keeps the
//! promises the README makes about it.

use serde_json::Value;

fn compose() -> Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docker-compose.yml"))
        .expect("docker-compose.yml at the repository root");
    yaml_serde::from_str(&text).expect("docker-compose.yml is valid YAML")
}

#[test]
fn janusgraph_is_pinned_and_health_checked_and_cpmem_waits_for_it() {
    let c = compose();
    let services = c["services"].as_object().expect("services");
    let jg = &services["janusgraph"];
    let image = jg["image"].as_str().expect("janusgraph image");
    assert_eq!(
        image, "janusgraph/janusgraph:1.1.0",
        "the official image, pinned"
    );
    assert!(jg["healthcheck"]["test"].is_array());
    assert_eq!(jg["environment"]["janusgraph.schema.default"], "none");
    assert!(
        jg["profiles"].is_null(),
        "the default setup needs no profile"
    );

    let cpmem = &services["cpmem"];
    assert_eq!(cpmem["build"], ".");
    assert_eq!(cpmem["environment"]["CPMEM_STORE"], "janusgraph");
    assert_eq!(
        cpmem["environment"]["CPMEM_JANUSGRAPH_URL"],
        "ws://janusgraph:8182/gremlin"
    );
    assert_eq!(
        cpmem["depends_on"]["janusgraph"]["condition"],
        "service_healthy"
    );
    assert!(
        std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/Dockerfile")).exists(),
        "cpmem is built from the Dockerfile"
    );

    // Every other image is pinned to a version too.
    for (name, service) in services {
        if let Some(image) = service["image"].as_str() {
            let tag = image.rsplit_once(':').map(|(_, t)| t).unwrap_or("");
            assert!(
                !tag.is_empty() && tag != "latest",
                "{name}: {image} is not pinned"
            );
        }
    }
}

#[test]
fn the_cluster_profile_brings_cassandra_and_elasticsearch() {
    let c = compose();
    for name in ["cassandra", "elasticsearch"] {
        let service = &c["services"][name];
        assert_eq!(
            service["profiles"],
            serde_json::json!(["cluster"]),
            "{name}"
        );
        assert!(service["healthcheck"]["test"].is_array(), "{name}");
    }
    // The JanusGraph template is switchable to the CQL + Elasticsearch one.
    let template = c["services"]["janusgraph"]["environment"]["JANUS_PROPS_TEMPLATE"]
        .as_str()
        .unwrap();
    assert!(
        template.starts_with("${CPMEM_JANUS_TEMPLATE:-"),
        "{template}"
    );
    for volume in c["services"]
        .as_object()
        .unwrap()
        .values()
        .filter_map(|s| s["volumes"].as_array())
        .flatten()
    {
        let named = volume.as_str().unwrap().split(':').next().unwrap();
        assert!(
            c["volumes"].get(named).is_some(),
            "volume {named} is declared"
        );
    }
}
