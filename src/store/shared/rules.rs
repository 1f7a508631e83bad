//! The rules every CP write keeps, whichever backend stores it. A JanusGraph script only
//! compares what it finds with what the caller sends (its transaction is the only place
//! that can do so atomically) and answers what it found; the verdict is given here.

use crate::store::StoreError;

/// Every write of a CP raises its version by one (a status change's script applies this
/// to the version it finds: `cp_status.groovy`).
pub(crate) fn next_version(version: u64) -> u64 {
    version + 1
}

/// A content change applies to the version the caller read, and keeps the CP's `cp_num`.
pub(crate) fn check_update(
    stored_version: u64,
    stored_cp_num: Option<u32>,
    expected_version: u64,
    new_cp_num: Option<u32>,
) -> Result<(), StoreError> {
    if stored_version != expected_version {
        return Err(StoreError::VersionConflict {
            expected: expected_version,
            current: stored_version,
        });
    }
    if stored_cp_num != new_cp_num {
        return Err(StoreError::Conflict("cp_num cannot be changed".into()));
    }
    Ok(())
}

/// A `cp_num` names one CP.
pub(crate) fn cp_num_taken(cp_num: u32, existing: &str) -> StoreError {
    StoreError::Conflict(format!(
        "cp_num {cp_num} is already stored as CP {existing}"
    ))
}

/// A key's secret is registered once.
pub(crate) fn key_taken() -> StoreError {
    StoreError::Conflict("this key is already registered".into())
}

/// Revoking the one live admin key is refused: nobody could manage keys afterwards.
pub(crate) fn last_admin() -> StoreError {
    StoreError::Conflict(
        "this is the last live admin key: revoking it would leave nobody able to manage keys. \
         Create another admin key first (POST /v1/keys with role admin, or \
         `cpmem keys create --role admin`), then revoke this one"
            .into(),
    )
}

/// An episode's outcome is recorded once.
pub(crate) fn outcome_recorded(episode: uuid::Uuid) -> StoreError {
    StoreError::Conflict(format!("episode {episode} already has an outcome"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_update_needs_the_version_read_and_the_same_cp_num() {
        assert!(check_update(3, Some(7), 3, Some(7)).is_ok());
        assert!(matches!(
            check_update(4, Some(7), 3, Some(7)),
            Err(StoreError::VersionConflict {
                expected: 3,
                current: 4
            })
        ));
        assert!(matches!(
            check_update(3, Some(7), 3, Some(8)),
            Err(StoreError::Conflict(m)) if m == "cp_num cannot be changed"
        ));
        assert!(check_update(3, None, 3, Some(8)).is_err());
        assert_eq!(next_version(3), 4);
    }
}
