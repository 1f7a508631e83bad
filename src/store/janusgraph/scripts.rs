//! The constant script texts: the shared prelude (and, for scripts that write CPs, audit
//! entries or counters, its write helpers) followed by one operation. Constant
//! text means the server compiles each once and serves it from its cache afterwards.

macro_rules! with_prelude {
    ($($file:literal),+) => {
        concat!(
            include_str!("scripts/prelude.groovy"),
            $("\n", include_str!(concat!("scripts/", $file))),+
        )
    };
}

/// Declares each prelude script and [`WITH_PRELUDE`], the list of them all, so the list
/// cannot miss one. The prelude goes with every request, so only the scripts that call the
/// write helpers carry them: the whole 5.7 KB head, helpers included, cost the server about
/// 0.2 ms per request (`scripts/bench-script-head.py`), an eighth of a CP read.
macro_rules! prelude_scripts {
    (
        prelude_only { $($name:ident = $file:literal;)* }
        with_write_helpers { $($writer:ident = $writer_file:literal;)* }
    ) => {
        $(pub const $name: &str = with_prelude!($file);)*
        $(pub const $writer: &str = with_prelude!("prelude_writes.groovy", $writer_file);)*
        /// Every script that starts with the prelude, for [`super::Gremlin::compile`].
        pub const WITH_PRELUDE: &[&str] = &[$($name,)* $($writer),*];
        #[cfg(test)]
        const PRELUDE_ONLY: &[&str] = &[$($name),*];
    };
}

prelude_scripts! {
    prelude_only {
        CP_GET = "cp_get.groovy";
        CP_LIST = "cp_list.groovy";
        CP_CHANGES = "cp_changes.groovy";
        AUDIT_LIST = "audit_list.groovy";
        KEY_READ = "key_read.groovy";
        EPISODE_READ = "episode_read.groovy";
        EPISODE_CPS = "episode_cps.groovy";
        REWARD_ADD = "reward_add.groovy";
        REWARD_TABLE = "reward_table.groovy";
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
    }
    with_write_helpers {
        CP_CREATE = "cp_create.groovy";
        CP_UPDATE = "cp_update.groovy";
        CP_STATUS = "cp_status.groovy";
        CP_DELETE = "cp_delete.groovy";
        AUDIT_APPEND = "audit_append.groovy";
        KEY_CREATE = "key_create.groovy";
        KEY_REVOKE = "key_revoke.groovy";
        EPISODE_CREATE = "episode_create.groovy";
        EPISODE_OUTCOME = "episode_outcome.groovy";
        PRELOAD_PINS = "preload_pins.groovy";
        ROUNDS_IMPORT = "rounds_import.groovy";
        LISTING_BACKFILL = "listing_backfill.groovy";
        RUN_WRITE = "run_write.groovy";
        RESTORE_WIPE = "restore_wipe.groovy";
        RESTORE_WRITE = "restore_write.groovy";
        RESTORE_FINISH = "restore_finish.groovy";
    }
}

/// Runs before any schema exists, so without the prelude's helpers and without bindings.
pub const MIGRATIONS_APPLIED: &str = include_str!("scripts/migrations_applied.groovy");
/// `/ready`'s probe: one indexed read, the cheapest request that proves the storage answers.
/// `graph.isOpen()` alone stays true for a BerkeleyJE environment that a thread interrupt
/// invalidated (a script stopped at the server's time limit), while every read fails.
pub const PING: &str =
    "g.V().has('schema_migration', 'migration_scope', 'schema').limit(1).toList(); graph.isOpen()";
/// The cheapest round trip, for the benches' floor.
pub const ROUND_TRIP: &str = "graph.isOpen()";

#[cfg(test)]
mod tests {
    use super::*;

    const PRELUDE: &str = include_str!("scripts/prelude.groovy");
    const WRITE_HELPERS: &str = include_str!("scripts/prelude_writes.groovy");

    /// Whether `body` calls, indexes or assigns `name` (a quoted label of the same word is
    /// not a use).
    fn uses(body: &str, name: &str) -> bool {
        let ident = |c: char| c.is_ascii_alphanumeric() || c == '_';
        body.match_indices(name).any(|(at, _)| {
            let before = body[..at].chars().next_back();
            let after = body[at + name.len()..].trim_start().chars().next();
            !before.is_some_and(ident) && matches!(after, Some('(' | '[' | '.' | '='))
        })
    }

    /// Groovy finds a missing helper only when the line that calls it runs, so a script sent
    /// without the write helpers must not name one.
    #[test]
    fn scripts_sent_without_the_write_helpers_call_none() {
        let helpers: Vec<&str> = WRITE_HELPERS
            .lines()
            .filter_map(|line| line.split_once(" = ").map(|(name, _)| name))
            .filter(|name| !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric()))
            .collect();
        for expected in ["setAll", "reserve", "audit", "writeGraph", "participants"] {
            assert!(helpers.contains(&expected), "{expected} in {helpers:?}");
        }
        for script in PRELUDE_ONLY {
            let body = script
                .strip_prefix(PRELUDE)
                .expect("starts with the prelude");
            for helper in &helpers {
                assert!(
                    !uses(body, helper),
                    "a prelude-only script calls {helper}:\n{body}"
                );
            }
        }
        let writer = CP_CREATE
            .strip_prefix(PRELUDE)
            .expect("starts with the prelude");
        assert!(writer.trim_start().starts_with(WRITE_HELPERS.trim_end()));
        assert!(uses(writer, "audit") && !uses("label 'audit'", "audit"));
    }
}
