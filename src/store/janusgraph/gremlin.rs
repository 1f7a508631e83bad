//! The calling convention every JanusGraph store uses, over one connection pool
//! ([`super::wire`]): a constant script (cached compiled on the server) with exactly one
//! binding `p`, a JSON text holding all values, answered by one JSON text.
//!
//! Why JSON text and not typed GraphSON values: strings cross untouched, absent values
//! (null) and number widths never meet GraphSON's types, and Groovy's own JSON reader and
//! writer do the rest on the server. Values never become script text.

use std::sync::Arc;
use std::time::Duration;

use futures::StreamExt;
use serde::de::DeserializeOwned;

use super::wire::{Pool, WireError};
use crate::store::{StoreError, StoreResult};

/// Round trips that take longer than this count as an outage.
const CALL_TIMEOUT: Duration = Duration::from_secs(15);
/// Schema steps may build indexes; the server's own limit is 30 s.
pub const MIGRATION_TIMEOUT: Duration = Duration::from_secs(45);
/// Writes that lose a lock race (BerkeleyJE SERIALIZABLE) are re-run this many times.
const ATTEMPTS: u32 = 12;
/// Runs of a script that met [`Failure::Inconsistent`] before it is refused (waits of 100,
/// 200 and 400 ms between them).
const INCONSISTENT_RUNS: u32 = 4;

/// One write at a time from this process, for writes that share a vertex with others: every
/// CP write raises its namespace's change counter. BerkeleyJE's SERIALIZABLE isolation
/// (needed for the unique indexes) then makes concurrent writers wait on each other's locks
/// until one times out: four writers changing four CPs' status at once managed 0.1–0.2
/// write/s with 62–75% refused, against 35–112/s one at a time
/// (`scripts/bench-janusgraph-writers.py`, README). Writes that only touch vertices of their
/// own (an episode, an audit entry, a lease, a training run's record) run side by side instead
/// ([`Gremlin::call_write_unqueued`]). Writers in other processes meet the retry loop.
static WRITE_LOCK: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

#[derive(Clone)]
pub struct Gremlin {
    pool: Arc<Pool>,
    url: String,
}

/// Why a call failed, before it becomes a [`StoreError`].
#[derive(Debug)]
enum Failure {
    /// Another transaction held what this one needed; the server rolled it back.
    Contention(String),
    /// The request was sent and its answer never came: the server may have run it.
    NoAnswer(String),
    /// What a moment of inconsistency explains, and otherwise a bug in a script, so it is
    /// re-run up to [`INCONSISTENT_RUNS`] times and then refused as a script error:
    /// - a declared property key missing: a closing graph drops its schema cache (the outage
    ///   test saw it); the schema test wants an undeclared key to end as a 500 naming it;
    /// - a property without a value on a vertex the script just found: on Cassandra an index
    ///   can show a vertex that another transaction is still writing (the cluster test's
    ///   node kill saw it for a participant's `name`).
    Inconsistent(String),
    Store(StoreError),
}

impl Failure {
    /// For calls that are not retried and write nothing the caller cannot read back:
    /// contention and a lost answer are then just unavailability.
    fn into_store_error(self) -> StoreError {
        match self {
            Failure::Store(e) => e,
            Failure::Contention(m) | Failure::NoAnswer(m) => StoreError::Unavailable(m),
            Failure::Inconsistent(m) => refused_script(&m),
        }
    }
}

/// Host, port and TLS from `ws://host:port/gremlin`. Gremlin Server's path is `/gremlin`,
/// so a different path is refused here. (Hand-written: four fields, not worth a URL crate.)
fn parse_url(url: &str) -> StoreResult<(String, u16, bool)> {
    let bad = |why: &str| StoreError::internal(format!("janusgraph.url {url:?}: {why}"));
    let (ssl, rest) = if let Some(rest) = url.strip_prefix("ws://") {
        (false, rest)
    } else if let Some(rest) = url.strip_prefix("wss://") {
        (true, rest)
    } else {
        return Err(bad("must start with ws:// or wss://"));
    };
    let (authority, path) = rest.split_once('/').unwrap_or((rest, "gremlin"));
    if path != "gremlin" {
        return Err(bad(
            "the path must be /gremlin (Gremlin Server's WebSocket path)",
        ));
    }
    let (host, port) = match authority.rsplit_once(':') {
        Some((host, port)) => (
            host,
            port.parse::<u16>()
                .map_err(|_| bad("the port is not a number"))?,
        ),
        None => (authority, 8182),
    };
    if host.is_empty() {
        return Err(bad("no host"));
    }
    Ok((host.trim_matches(['[', ']']).to_owned(), port, ssl))
}

impl Gremlin {
    /// Builds the pool; connections are opened on first use and re-opened after an outage.
    pub async fn connect(url: &str, pool_size: u32) -> StoreResult<Self> {
        let (host, port, ssl) = parse_url(url)?;
        Ok(Self {
            pool: Arc::new(Pool::new(host, port, ssl, pool_size)),
            url: url.to_owned(),
        })
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    /// Runs `script` with `params` as binding `p` and parses its JSON answer; re-runs it
    /// when it lost a lock race (the server rolled the whole transaction back, so a re-run
    /// cannot double anything).
    pub async fn call<T: DeserializeOwned>(
        &self,
        script: &str,
        params: &serde_json::Value,
    ) -> StoreResult<T> {
        self.call_as(script, params, false).await
    }

    async fn call_as<T: DeserializeOwned>(
        &self,
        script: &str,
        params: &serde_json::Value,
        writes: bool,
    ) -> StoreResult<T> {
        let binding = params.to_string();
        let mut last = String::new();
        let mut inconsistent = 0;
        // Whether an earlier run of this write failed inside its commit, where the store may
        // already hold its changes.
        let mut maybe_committed = false;
        for attempt in 0..ATTEMPTS {
            match self.eval(script, Some(&binding), CALL_TIMEOUT).await {
                Ok(text) => return parse_answer(&text),
                // The re-run may have found this write's own values, stored by that commit.
                Err(Failure::Store(StoreError::Conflict(m))) if maybe_committed => {
                    return Err(StoreError::OutcomeUnknown(format!(
                        "a run of this write failed while committing ({last}), and its re-run \
                         found a value it sets already stored ({m})"
                    )));
                }
                Err(Failure::Store(e @ StoreError::Internal { .. })) => {
                    return Err(self.refused_unless_going_away(e).await);
                }
                Err(Failure::Store(e)) => return Err(e),
                // Not re-run: a write that was applied must not be applied twice.
                Err(Failure::NoAnswer(m)) if writes => return Err(StoreError::OutcomeUnknown(m)),
                Err(Failure::NoAnswer(m)) => return Err(StoreError::Unavailable(m)),
                Err(Failure::Inconsistent(m)) => {
                    inconsistent += 1;
                    if inconsistent == INCONSISTENT_RUNS {
                        return Err(self.refused_unless_going_away(refused_script(&m)).await);
                    }
                    last = m;
                    tokio::time::sleep(Duration::from_millis(50 << inconsistent)).await;
                }
                Err(Failure::Contention(message)) => {
                    maybe_committed |= writes && message.contains(COMMIT_FAILED);
                    last = message;
                    let jitter = rand::random_range(0..20u64);
                    let backoff = (10u64 << attempt.min(6)).min(500);
                    tokio::time::sleep(Duration::from_millis(backoff + jitter)).await;
                }
            }
        }
        Err(StoreError::Unavailable(format!(
            "JanusGraph refused the write {ATTEMPTS} times (contention or a failing store): {last}"
        )))
    }

    /// A script error is a bug (a 500) only while the server is well. A server going down
    /// answers scripts with errors no list here foresees (the outage test met a declared
    /// property key said to be missing, and once a 500 whose message was not kept): if the
    /// probe `/ready` uses fails now, the error was the outage's, and says so as a 503.
    async fn refused_unless_going_away(&self, refused: StoreError) -> StoreError {
        match self.expect_open(super::scripts::PING).await {
            Ok(()) => refused,
            Err(probe) => StoreError::Unavailable(format!(
                "JanusGraph failed a script while it was going away ({refused}); then: {probe}"
            )),
        }
    }

    /// Runs a probe that answers `graph.isOpen()` (`/ready`'s, or the bare round trip):
    /// `Ok` only if it ran and the graph says it is open.
    pub async fn expect_open(&self, probe: &str) -> StoreResult<()> {
        let answer = self.run_plain(probe, Duration::from_secs(2)).await?;
        if answer.contains("true") {
            Ok(())
        } else {
            Err(StoreError::Unavailable(format!(
                "the graph is not open ({answer})"
            )))
        }
    }

    /// [`Gremlin::call`] for a script that writes: queued behind this process's other writes.
    pub async fn call_write<T: DeserializeOwned>(
        &self,
        script: &str,
        params: &serde_json::Value,
    ) -> StoreResult<T> {
        let _one_writer = WRITE_LOCK.lock().await;
        self.call_as(script, params, true).await
    }

    /// [`Gremlin::call_write`] without the queue, for a write of vertices of its own that
    /// need not wait behind this process's CP writes: a robot's new episode, an audit entry, a
    /// lease renewal (behind an import it would let the lease run out). It meets the retry
    /// loop, like other processes.
    pub async fn call_write_unqueued<T: DeserializeOwned>(
        &self,
        script: &str,
        params: &serde_json::Value,
    ) -> StoreResult<T> {
        self.call_as(script, params, true).await
    }

    /// Has the server compile `scripts` (each starts with the prelude, which returns at once
    /// for `p = "compile-only"`) so the first real requests do not wait for Groovy: a cold
    /// compile takes 0.2 to 1 s each, and many at once on a busy machine can outlast
    /// [`CALL_TIMEOUT`]. Once per server URL and process; the server keeps the classes.
    pub async fn compile(&self, scripts: &[&str]) -> StoreResult<()> {
        static COMPILED_ON: std::sync::Mutex<Vec<String>> = std::sync::Mutex::new(Vec::new());
        let done = |list: &Vec<String>| list.iter().any(|u| u == &self.url);
        if done(&COMPILED_ON.lock().expect("compiled-on list")) {
            return Ok(());
        }
        let started = std::time::Instant::now();
        let marker = "compile-only".to_owned();
        let results: Vec<_> = futures::stream::iter(scripts)
            .map(|script| self.eval(script, Some(&marker), MIGRATION_TIMEOUT))
            .buffer_unordered(2)
            .collect()
            .await;
        for result in results {
            result.map_err(Failure::into_store_error)?;
        }
        tracing::debug!(scripts = scripts.len(), elapsed = ?started.elapsed(), "Gremlin scripts compiled");
        let mut list = COMPILED_ON.lock().expect("compiled-on list");
        if !done(&list) {
            list.push(self.url.clone());
        }
        Ok(())
    }

    /// Runs a script without bindings (schema steps), answering its text result.
    pub async fn run_plain(&self, script: &str, timeout: Duration) -> StoreResult<String> {
        self.eval(script, None, timeout)
            .await
            .map_err(Failure::into_store_error)
    }

    async fn eval(
        &self,
        script: &str,
        binding: Option<&String>,
        timeout: Duration,
    ) -> Result<String, Failure> {
        let bindings: Vec<(&str, &str)> = match binding {
            Some(b) => vec![("p", b.as_str())],
            None => Vec::new(),
        };
        match tokio::time::timeout(timeout, self.pool.eval(script, &bindings)).await {
            // Waiting for a connection gives up sooner (5 s), so the request was sent.
            Err(_) => Err(Failure::NoAnswer(format!(
                "JanusGraph did not answer within {timeout:?}"
            ))),
            Ok(Err(e)) => Err(classify(e)),
            Ok(Ok(None)) => Ok(String::new()),
            Ok(Ok(Some(serde_json::Value::String(s)))) => Ok(s),
            Ok(Ok(Some(other))) => Ok(other.to_string()),
        }
    }
}

fn refused_script(why: &str) -> StoreError {
    StoreError::internal(format!("JanusGraph refused a script {why}"))
}

fn parse_answer<T: DeserializeOwned>(text: &str) -> StoreResult<T> {
    serde_json::from_str(text).map_err(|e| {
        StoreError::caused(format!("unexpected answer from JanusGraph: {text:.200}"), e)
    })
}

/// What JanusGraph says when it refuses a script because it is shutting down (the graph,
/// its ID pools or its storage closed under the request). The script did not commit.
/// ("Graph has been closed", "ID Pool has been closed for partition ...", BerkeleyJE's
/// "Database was closed", ...)
const SHUTTING_DOWN: &[&str] = &[
    "has been closed",
    "has been shut down",
    "Database was closed",
    "Environment is invalid",
    // The graph closed under a running script: its transaction went with it, uncommitted.
    "the enclosing transaction is closed",
    // The same a moment later, once the graph has dropped its transactions' thread-locals
    // (the outage test saw it: `Cannot invoke "java.lang.ThreadLocal.set(Object)" because
    // "this.txs" is null`).
    "\"this.txs\" is null",
];

/// JanusGraph's message when storing a transaction's changes failed: either a lost lock race
/// (nothing stored) or a storage error part-way (some or all of it may be stored).
const COMMIT_FAILED: &str = "Could not commit transaction";

/// Unique indexes on vertices that scripts look up and add only when absent (a namespace's
/// robot and counter, a participant, a reward row, an imported round, a lease...). A
/// violation of one means the lookup missed a vertex that is there: another transaction added
/// it in between, or a closing graph (whose schema cache is already gone) answered wrongly.
/// Either way the script's transaction was rolled back and a re-run looks again; it is not
/// the caller's conflict.
const LOOKED_UP_FIRST: &[&str] = &[
    "robotByNs",
    "counterByNs",
    "participantByName",
    "preloadByNs",
    "rewardByKey",
    "episodeByImportKey",
    "leaseByName",
    "runById",
    "plotByName",
];

const UNIQUENESS_VIOLATED: &str = "violates a uniqueness constraint";

/// The index named by JanusGraph's "… violates a uniqueness constraint [name]".
fn violated_unique_index(message: &str) -> Option<&str> {
    let (_, rest) = message.split_once(UNIQUENESS_VIOLATED)?;
    let (name, _) = rest.trim_start().strip_prefix('[')?.split_once(']')?;
    Some(name)
}

/// Script errors all arrive as code 597 (598 is the server's own time-out): tell them
/// apart by message. A script error means the server answered, so nothing it refused was
/// committed; only a socket that broke while the answer was awaited leaves that unknown.
fn classify(e: WireError) -> Failure {
    match e {
        WireError::Server { code, message } => {
            let contention = [
                "Lock expired",
                "Deadlock",
                "LockConflict",
                "LockTimeout",
                "Lock timeout",
                // Two transactions in this JanusGraph took one locked key at once (a lease,
                // a cp_num, the change counter: migrations 0005 to 0007).
                "Local lock contention",
                // The same on Cassandra: another replica's transaction took the locked key
                // between this one's lock claim and its check.
                "Expected value mismatch",
                "TemporaryLockingException",
                "PermanentLockingException",
                "Could not commit transaction due to exception during persistence",
                // A vertex the script had loaded went away under it: another
                // transaction removed it, or the graph is closing (its caches are
                // cleared). The script rolled back; a re-run sees the store as it is.
                "was removed",
                // The storage layer failed the operation without saying why in the message:
                // under load, BerkeleyJE's SERIALIZABLE read and write locks time out this
                // way (a 503 in CI's HTTP suite). A closing store also answers it, and then
                // the re-runs end in one of the outage answers above or a lost connection.
                "Could not execute operation due to backend exception",
            ];
            const INCONSISTENT: &[&str] = &[
                "Property Key with given name does not exist",
                "The property does not exist as the key has no associated value",
            ];
            if INCONSISTENT.iter().any(|m| message.contains(m)) {
                Failure::Inconsistent(format!("(code {code}): {message}"))
            } else if message.contains(UNIQUENESS_VIOLATED) {
                match violated_unique_index(&message) {
                    Some(index) if LOOKED_UP_FIRST.contains(&index) => Failure::Contention(message),
                    index => Failure::Store(StoreError::Conflict(format!(
                        "a value that must be unique is already stored{}",
                        index.map(|i| format!(" ({i})")).unwrap_or_default()
                    ))),
                }
            } else if SHUTTING_DOWN.iter().any(|m| message.contains(m)) {
                Failure::Store(StoreError::Unavailable(format!(
                    "JanusGraph is shutting down: {message}"
                )))
            } else if contention.iter().any(|c| message.contains(c)) {
                Failure::Contention(message)
            } else if code == 598 {
                Failure::Store(StoreError::Unavailable(format!(
                    "JanusGraph timed out: {message}"
                )))
            } else {
                Failure::Store(refused_script(&format!("(code {code}): {message}")))
            }
        }
        WireError::Garbled(m) => Failure::Store(StoreError::internal(m)),
        // The socket broke while the answer was awaited: the request may have run.
        WireError::Lost(m) => Failure::NoAnswer(m),
        // Connection refused, no free connection in time: the server is away.
        WireError::Unreachable(m) => Failure::Store(StoreError::Unavailable(m)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A script error as the server answers it.
    fn req(message: &str) -> WireError {
        WireError::Server {
            code: 597,
            message: message.to_owned(),
        }
    }

    #[test]
    fn urls_give_host_port_and_tls() {
        assert_eq!(
            parse_url("ws://127.0.0.1:8182/gremlin").unwrap(),
            ("127.0.0.1".into(), 8182, false)
        );
        assert_eq!(
            parse_url("wss://jg.example:443/gremlin").unwrap(),
            ("jg.example".into(), 443, true)
        );
        assert_eq!(
            parse_url("ws://janusgraph").unwrap(),
            ("janusgraph".into(), 8182, false)
        );
        for bad in [
            "http://x:1/gremlin",
            "ws://x:1/other",
            "ws://:1/gremlin",
            "ws://x:y/gremlin",
        ] {
            assert!(parse_url(bad).is_err(), "{bad}");
        }
    }

    /// Each name is a unique index that a migration declares, so a renamed index cannot
    /// silently turn its lost races back into 409s.
    #[test]
    fn the_looked_up_first_indexes_are_declared_unique() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/migrations/janusgraph");
        let migrations: String = std::fs::read_dir(dir)
            .expect("the migrations folder")
            .map(|entry| std::fs::read_to_string(entry.unwrap().path()).unwrap())
            .collect();
        let lines: Vec<&str> = migrations.lines().collect();
        for name in LOOKED_UP_FIRST {
            let quoted = format!("'{name}'");
            // A declaration: its line and the `.method()` lines that continue it.
            let declared = (0..lines.len()).any(|at| {
                let continued = lines[at + 1..]
                    .iter()
                    .take_while(|l| l.trim_start().starts_with('.'));
                let declaration: Vec<&str> = std::iter::once(lines[at])
                    .chain(continued.copied())
                    .collect();
                let declaration = declaration.join(" ");
                lines[at].contains(&quoted)
                    && (declaration.contains("true)") || declaration.contains(".unique()"))
            });
            assert!(declared, "{name} is not declared as a unique index");
        }
    }

    #[test]
    fn errors_are_classified_by_message() {
        assert!(matches!(
            classify(req(
                "Adding this property for key [~T$SchemaName] and value [x] violates a uniqueness constraint [cpByNum]"
            )),
            Failure::Store(StoreError::Conflict(_))
        ));
        // A get-or-create that lost its race (or met a closing graph) is re-run, not a 409.
        assert!(matches!(
            classify(req(
                "Adding this property for key [~T$SchemaName] and value [x] violates a uniqueness constraint [participantByName]"
            )),
            Failure::Contention(_)
        ));
        match classify(req(
            "Adding this property for key [cp_id] and value [x] violates a uniqueness constraint [cpById]",
        )) {
            Failure::Store(StoreError::Conflict(m)) => assert!(m.ends_with("(cpById)"), "{m}"),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            classify(req("Deadlock was detected")),
            Failure::Contention(_)
        ));
        // BerkeleyJE's lock time-out under load, with the cause left out of the message.
        assert!(matches!(
            classify(req("Could not execute operation due to backend exception")),
            Failure::Contention(_)
        ));
        // A lost lock race on Cassandra (three replicas taking the schedule lease at once).
        assert!(matches!(
            classify(req(
                "Expected value mismatch for KeyColumn [k=0x0x0352, c=0x0x00]: expected=[] vs actual=[0x5C6088] (store=graphindex)"
            )),
            Failure::Contention(_)
        ));
        assert!(matches!(
            classify(req("No such property: foo")),
            Failure::Store(StoreError::Internal { .. })
        ));
        assert!(matches!(
            classify(WireError::Unreachable(
                "no free connection within 5s".into()
            )),
            Failure::Store(StoreError::Unavailable(_))
        ));
    }

    #[test]
    fn a_clean_shutdown_is_an_outage_and_a_lost_answer_is_told_apart() {
        // What a stopping JanusGraph answered in issue 11: an outage, not a bug.
        assert!(matches!(
            classify(req("Graph has been closed")),
            Failure::Store(StoreError::Unavailable(_))
        ));
        // Seen in CI, a script running as the graph closed.
        assert!(matches!(
            classify(req(
                "Operation cannot be executed because the enclosing transaction is closed"
            )),
            Failure::Store(StoreError::Unavailable(_))
        ));
        assert!(matches!(
            classify(req(
                "Cannot invoke \"java.lang.ThreadLocal.set(Object)\" because \"this.txs\" is null"
            )),
            Failure::Store(StoreError::Unavailable(_))
        ));
        // Seen in CI, the instant the graph closed under a running write: re-run, and the
        // re-run meets the closed graph (an outage) or a store that answers.
        assert!(matches!(
            classify(req("Vertex with id 40976584 was removed.")),
            Failure::Contention(_)
        ));
        // Seen in the outage test, a write as the graph closed under it.
        assert!(matches!(
            classify(req(
                "Property Key with given name does not exist: ticks_lasted"
            )),
            Failure::Inconsistent(_)
        ));
        assert!(matches!(
            classify(req(
                "The property does not exist as the key has no associated value for the provided element: v[41545864]:name"
            )),
            Failure::Inconsistent(_)
        ));
        // Nothing was sent: the server was not there.
        assert!(matches!(
            classify(WireError::Unreachable("Connection refused".into())),
            Failure::Store(StoreError::Unavailable(_))
        ));
        // The socket broke while the answer was awaited.
        assert!(matches!(
            classify(WireError::Lost("Connection reset by peer".into())),
            Failure::NoAnswer(_)
        ));
    }
}
