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

/// `key=value` lines of a JanusGraph properties template under `scripts/`.
fn properties(path: &str) -> std::collections::HashMap<String, String> {
    let path = format!("{}/scripts/{path}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    text.lines()
        .filter(|line| !line.starts_with('#'))
        .filter_map(|line| line.split_once('='))
        .map(|(k, v)| (k.trim().to_owned(), v.trim().to_owned()))
        .collect()
}

/// The dev cluster's JanusGraph properties (scripts/cluster.sh).
fn cluster_properties() -> std::collections::HashMap<String, String> {
    properties("cluster/janusgraph-cql.properties.in")
}

/// Each of `keys` is set in the compose JanusGraph's `environment` (as `janusgraph.KEY`)
/// to what `properties` has.
fn assert_compose_sets_as(
    environment: &Value,
    properties: &std::collections::HashMap<String, String>,
    keys: &[&str],
) {
    for key in keys {
        assert_eq!(
            environment[format!("janusgraph.{key}")].as_str(),
            Some(properties[*key].as_str()),
            "{key}: compose and scripts/ agree"
        );
    }
}

#[test]
fn the_compose_berkeleyje_locks_as_scripts_janusgraph_sh_does() {
    let c = compose();
    assert_compose_sets_as(
        &c["services"]["janusgraph"]["environment"],
        &properties("janusgraph/janusgraph.properties.in"),
        &[
            "storage.berkeleyje.isolation-level",
            "storage.berkeleyje.ext.je.lock.timeout",
        ],
    );
}

#[test]
fn the_cluster_profile_runs_what_scripts_cluster_sh_runs() {
    let c = compose();
    let services = c["services"].as_object().expect("services");
    // Three Cassandra nodes of the script's version, seeded by the first.
    let script =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/cluster.sh"))
            .unwrap();
    let version = script
        .lines()
        .find_map(|line| line.strip_prefix("C_VERSION="))
        .expect("cluster.sh names its Cassandra version");
    for i in 1..=3 {
        let node = &services[&format!("cassandra-{i}")];
        assert_eq!(
            node["profiles"],
            serde_json::json!(["cluster"]),
            "cassandra-{i}"
        );
        assert_eq!(
            node["image"],
            format!("cassandra:{version}"),
            "cassandra-{i}"
        );
        assert_eq!(node["environment"]["CASSANDRA_SEEDS"], "cassandra-1");
        assert!(node["healthcheck"]["test"].is_array(), "cassandra-{i}");
        assert_eq!(
            c["services"]["janusgraph"]["depends_on"][format!("cassandra-{i}")]["required"],
            false,
            "JanusGraph waits for cassandra-{i} only in the cluster profile"
        );
    }
    assert!(
        !services.contains_key("elasticsearch"),
        "nothing indexes into Elasticsearch: the migrations declare composite indexes only"
    );
    // JanusGraph on CQL with the script's replication and consistency.
    let jg = &c["services"]["janusgraph"]["environment"];
    let template = jg["JANUS_PROPS_TEMPLATE"].as_str().unwrap();
    assert!(
        template.starts_with("${CPMEM_JANUS_TEMPLATE:-"),
        "{template}"
    );
    let properties = cluster_properties();
    assert_eq!(properties["storage.backend"], "cql");
    assert_compose_sets_as(
        jg,
        &properties,
        &[
            "storage.cql.replication-strategy-class",
            "storage.cql.replication-factor",
            "storage.cql.read-consistency-level",
            "storage.cql.write-consistency-level",
            "storage.cql.local-datacenter",
            "schema.default",
        ],
    );
    assert_eq!(
        jg["janusgraph.storage.hostname"]
            .as_str()
            .unwrap()
            .split(',')
            .count(),
        properties["storage.hostname"].split(',').count(),
        "every node a contact point"
    );
    // Two cpmem replicas on it, each with a name of its own.
    let replicas: Vec<&str> = ["cpmem", "cpmem-b"]
        .iter()
        .map(|name| {
            let env = &services[*name]["environment"];
            assert_eq!(
                env["CPMEM_JANUSGRAPH_URL"], "ws://janusgraph:8182/gremlin",
                "{name}"
            );
            env["CPMEM_REPLICA_ID"].as_str().unwrap()
        })
        .collect();
    assert_ne!(replicas[0], replicas[1]);
    assert_eq!(
        services["cpmem-b"]["profiles"],
        serde_json::json!(["cluster"])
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
