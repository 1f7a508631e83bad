//! Making a run's selection the one robots get, or turning it down.

use uuid::Uuid;

use crate::domain::{Activation, Actor, Review, ReviewDecision, RunStatus, Status};
use crate::store::{Store, StoreError};

#[derive(Debug, thiserror::Error)]
pub enum ActivationError {
    #[error("run {id} has status {status}; only a succeeded run can be activated or rejected")]
    NotSucceeded { id: Uuid, status: &'static str },
    #[error("run {0} selected no CP")]
    NothingSelected(Uuid),
    #[error(
        "run {run} selected CP {cp}, which has been disabled since; train again or enable the CP"
    )]
    DisabledCp { run: Uuid, cp: Uuid },
    #[error("run {run} selected CP {cp}, which has been deleted since; train again")]
    DeletedCp { run: Uuid, cp: Uuid },
    #[error("run {0} was rejected; a rejected selection cannot be activated")]
    Rejected(Uuid),
    #[error("run {0}'s selection is the active one; it cannot be rejected")]
    Active(Uuid),
    #[error(transparent)]
    Store(#[from] StoreError),
}

/// Activates run `id`'s selection (a succeeded, unrejected run whose CPs are all still
/// active). Activating an older run again is how an operator rolls back.
pub async fn activate(
    store: &dyn Store,
    id: Uuid,
    actor: &Actor,
) -> Result<Activation, ActivationError> {
    let mut run = store.get_run(id).await?;
    if run.status != RunStatus::Succeeded {
        return Err(ActivationError::NotSucceeded {
            id,
            status: run.status.as_str(),
        });
    }
    if run
        .review
        .as_ref()
        .is_some_and(|r| r.decision == ReviewDecision::Rejected)
    {
        return Err(ActivationError::Rejected(id));
    }
    if run.selected_cps.is_empty() {
        return Err(ActivationError::NothingSelected(id));
    }
    for &cp in &run.selected_cps {
        match store.get_pattern(cp).await? {
            Some(pattern) if pattern.status == Status::Active => {}
            Some(_) => return Err(ActivationError::DisabledCp { run: id, cp }),
            None => return Err(ActivationError::DeletedCp { run: id, cp }),
        }
    }
    let now = crate::store::now();
    let activation = Activation {
        id: Uuid::new_v4(),
        run_id: id,
        cps: run.selected_cps.clone(),
        activated_by: actor.name.clone(),
        activated_at: now,
        deactivated_at: None,
        selected: run.result.as_ref().and_then(|r| r.get("selected")).cloned(),
    };
    run.review = Some(Review {
        decision: ReviewDecision::Activated,
        by: actor.name.clone(),
        at: now,
        reason: None,
    });
    store.activate(&activation, &run, actor).await?;
    tracing::info!(run = %id, by = %actor.name, "selection activated");
    Ok(activation)
}

/// Records an operator's "no" to run `id`'s selection, with the reason.
pub async fn reject(
    store: &dyn Store,
    id: Uuid,
    reason: &str,
    actor: &Actor,
) -> Result<(), ActivationError> {
    let mut run = store.get_run(id).await?;
    if run.status != RunStatus::Succeeded {
        return Err(ActivationError::NotSucceeded {
            id,
            status: run.status.as_str(),
        });
    }
    if store
        .active_activation()
        .await?
        .is_some_and(|a| a.run_id == id)
    {
        return Err(ActivationError::Active(id));
    }
    run.review = Some(Review {
        decision: ReviewDecision::Rejected,
        by: actor.name.clone(),
        at: crate::store::now(),
        reason: Some(reason.to_owned()),
    });
    store.reject(&run, actor).await?;
    Ok(())
}
