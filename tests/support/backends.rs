//! The stores the conformance suite runs against: a fresh embedded store in a temp dir,
//! and JanusGraph (`CPMEM_JANUSGRAPH_URL`) in a fresh namespace of its own.

use std::sync::Arc;

use cpmem::config::JanusGraphSettings;
use cpmem::domain::{Pattern, Status};
use cpmem::store::embedded::EmbeddedStore;
use cpmem::store::janusgraph::JanusGraphStore;
use cpmem::store::{Cursor, PageRequest, PatternFilter, PatternStore, Store};

pub type Backend = Arc<dyn Store>;

pub const DEFAULT_URL: &str = "ws://127.0.0.1:8182/gremlin";

pub fn embedded() -> (Backend, tempfile::TempDir) {
    let dir = tempfile::tempdir().expect("temp dir");
    let store = EmbeddedStore::open(dir.path()).expect("embedded store opens");
    (Arc::new(store), dir)
}

pub fn janusgraph_url() -> String {
    std::env::var("CPMEM_JANUSGRAPH_URL").unwrap_or_else(|_| DEFAULT_URL.to_owned())
}

/// A namespace no other test uses.
pub fn fresh_namespace() -> String {
    format!("test-{}", uuid::Uuid::new_v4().simple())
}

pub fn janusgraph_settings(namespace: &str) -> JanusGraphSettings {
    JanusGraphSettings {
        url: janusgraph_url(),
        pool_size: 4,
        namespace: namespace.to_owned(),
    }
}

/// JanusGraph in a fresh namespace; `None` (after a loud message) when no server answers,
/// except under `CI=true`, where that fails the test.
pub async fn janusgraph_store() -> Option<JanusGraphStore> {
    let url = janusgraph_url();
    match JanusGraphStore::open(&janusgraph_settings(&fresh_namespace())).await {
        Ok(store) => Some(store),
        Err(cpmem::store::StoreError::Unavailable(why)) => {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("CI=true and JanusGraph at {url} is unavailable: {why}");
            }
            eprintln!(
                "\n!!!!!!!! SKIPPED: no JanusGraph at {url} ({why}).\n\
                 !!!!!!!! Start one with scripts/janusgraph.sh start (CI=true makes this a failure).\n"
            );
            None
        }
        Err(other) => panic!("JanusGraph at {url} answered but the store did not open: {other}"),
    }
}

pub async fn janusgraph() -> Option<Backend> {
    janusgraph_store().await.map(|s| Arc::new(s) as Backend)
}

/// Every CP `filter` lists, following the cursor `limit` at a time.
pub async fn every_page<S: PatternStore + ?Sized>(
    store: &S,
    filter: &PatternFilter,
    limit: usize,
) -> Vec<Pattern> {
    let mut seen = Vec::new();
    let mut after = None;
    loop {
        let page = store
            .list_patterns(filter, PageRequest { after, limit })
            .await
            .unwrap();
        seen.extend(page.items);
        match page.next_cursor {
            Some(c) => after = Some(Cursor::decode(&c).unwrap()),
            None => return seen,
        }
    }
}

/// The counts of the whole store: all, active, disabled, pending (JanusGraph keeps them on
/// its namespace's counter).
pub async fn counts_by_status<S: PatternStore + ?Sized>(store: &S) -> Vec<u64> {
    let mut counts = vec![
        store
            .count_patterns(&PatternFilter::default())
            .await
            .unwrap(),
    ];
    for status in [Status::Active, Status::Disabled, Status::Pending] {
        let filter = PatternFilter {
            status: Some(status),
            ..Default::default()
        };
        counts.push(store.count_patterns(&filter).await.unwrap());
    }
    counts
}
