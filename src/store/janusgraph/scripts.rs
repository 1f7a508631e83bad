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

/// Declares each prelude script and [`WITH_PRELUDE`], the list of them all, so the list
/// cannot miss one.
macro_rules! prelude_scripts {
    ($($name:ident = $file:literal;)*) => {
        $(pub const $name: &str = with_prelude!($file);)*
        /// Every script that starts with the prelude, for [`super::Gremlin::compile`].
        pub const WITH_PRELUDE: &[&str] = &[$($name),*];
    };
}

prelude_scripts! {
    CP_CREATE = "cp_create.groovy";
    CP_GET = "cp_get.groovy";
    CP_LIST = "cp_list.groovy";
    CP_UPDATE = "cp_update.groovy";
    CP_STATUS = "cp_status.groovy";
    CP_DELETE = "cp_delete.groovy";
    CP_CHANGES = "cp_changes.groovy";
    AUDIT_APPEND = "audit_append.groovy";
    AUDIT_LIST = "audit_list.groovy";
    KEY_CREATE = "key_create.groovy";
    KEY_READ = "key_read.groovy";
    KEY_REVOKE = "key_revoke.groovy";
    EPISODE_CREATE = "episode_create.groovy";
    EPISODE_READ = "episode_read.groovy";
    EPISODE_CPS = "episode_cps.groovy";
    EPISODE_OUTCOME = "episode_outcome.groovy";
    PRELOAD_PINS = "preload_pins.groovy";
    REWARD_ADD = "reward_add.groovy";
    REWARD_TABLE = "reward_table.groovy";
    ROUNDS_IMPORT = "rounds_import.groovy";
    LISTING_BACKFILL = "listing_backfill.groovy";
    RUN_WRITE = "run_write.groovy";
    RUN_READ = "run_read.groovy";
    PLOT = "plot.groovy";
    ACTIVATIONS = "activations.groovy";
    LEASE_ACQUIRE = "lease_acquire.groovy";
    LEASE_RELEASE = "lease_release.groovy";
    LEASE_READ = "lease_read.groovy";
    MIGRATION_RECORD = "migration_record.groovy";
    BACKUP_READ = "backup_read.groovy";
    BACKUP_STATE = "backup_state.groovy";
    RESTORE_BEGIN = "restore_begin.groovy";
    RESTORE_WIPE = "restore_wipe.groovy";
    RESTORE_WRITE = "restore_write.groovy";
    RESTORE_FINISH = "restore_finish.groovy";
}

/// Runs before any schema exists, so without the prelude's helpers and without bindings.
pub const MIGRATIONS_APPLIED: &str = include_str!("scripts/migrations_applied.groovy");
/// The cheapest round trip that proves the graph is open.
pub const PING: &str = "graph.isOpen()";
