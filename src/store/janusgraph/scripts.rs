//! The constant script texts: the shared prelude followed by one operation. Constant
//! text means the server compiles each once and serves it from its cache afterwards.

macro_rules! with_prelude {
    ($file:literal) => {
        concat!(
            include_str!("scripts/prelude.groovy"),
            "\n",
            include_str!(concat!("scripts/", $file))
        )
    };
}

pub const CP_CREATE: &str = with_prelude!("cp_create.groovy");
pub const CP_GET: &str = with_prelude!("cp_get.groovy");
pub const CP_LIST: &str = with_prelude!("cp_list.groovy");
pub const CP_UPDATE: &str = with_prelude!("cp_update.groovy");
pub const CP_STATUS: &str = with_prelude!("cp_status.groovy");
pub const CP_DELETE: &str = with_prelude!("cp_delete.groovy");
pub const CP_CHANGES: &str = with_prelude!("cp_changes.groovy");
pub const AUDIT_APPEND: &str = with_prelude!("audit_append.groovy");
pub const AUDIT_LIST: &str = with_prelude!("audit_list.groovy");
pub const KEY_CREATE: &str = with_prelude!("key_create.groovy");
pub const KEY_READ: &str = with_prelude!("key_read.groovy");
pub const KEY_REVOKE: &str = with_prelude!("key_revoke.groovy");
pub const EPISODE_CREATE: &str = with_prelude!("episode_create.groovy");
pub const EPISODE_READ: &str = with_prelude!("episode_read.groovy");
pub const EPISODE_CPS: &str = with_prelude!("episode_cps.groovy");
pub const EPISODE_OUTCOME: &str = with_prelude!("episode_outcome.groovy");
pub const PRELOAD_PINS: &str = with_prelude!("preload_pins.groovy");
pub const REWARD_ADD: &str = with_prelude!("reward_add.groovy");
pub const REWARD_TABLE: &str = with_prelude!("reward_table.groovy");
pub const ROUNDS_IMPORT: &str = with_prelude!("rounds_import.groovy");
pub const RUN_WRITE: &str = with_prelude!("run_write.groovy");
pub const RUN_READ: &str = with_prelude!("run_read.groovy");
pub const PLOT: &str = with_prelude!("plot.groovy");
pub const ACTIVATIONS: &str = with_prelude!("activations.groovy");
pub const MIGRATION_RECORD: &str = with_prelude!("migration_record.groovy");
/// Every script that starts with the prelude, for [`crate::store::janusgraph::Gremlin::compile`].
pub const WITH_PRELUDE: &[&str] = &[
    CP_CREATE,
    CP_GET,
    CP_LIST,
    CP_UPDATE,
    CP_STATUS,
    CP_DELETE,
    CP_CHANGES,
    AUDIT_APPEND,
    AUDIT_LIST,
    KEY_CREATE,
    KEY_READ,
    KEY_REVOKE,
    EPISODE_CREATE,
    EPISODE_READ,
    EPISODE_CPS,
    EPISODE_OUTCOME,
    PRELOAD_PINS,
    REWARD_ADD,
    REWARD_TABLE,
    ROUNDS_IMPORT,
    RUN_WRITE,
    RUN_READ,
    PLOT,
    ACTIVATIONS,
    MIGRATION_RECORD,
];

/// Runs before any schema exists, so without the prelude's helpers and without bindings.
pub const MIGRATIONS_APPLIED: &str = include_str!("scripts/migrations_applied.groovy");
/// The cheapest round trip that proves the graph is open.
pub const PING: &str = "graph.isOpen()";
