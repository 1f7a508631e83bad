//! One tick, from the robot's facts to its answer: validate the facts, match them in
//! the robot's memory, and decide what the robot does (the study's rules).

use serde::Serialize;
use serde_json::value::RawValue;
use utoipa::ToSchema;
use uuid::Uuid;

use super::decision::{AgentState, UcbScore, choose, ucb_scores};
use super::facts::{FactInput, normalize_facts};
use super::index::{Key, Memory, Scope, Snapshot, Source, Standing, TruthTable};
use crate::domain::{Condition, CpRef, RewardTable, ValidationError};

/// Matches returned unless `limit` says otherwise, and the largest `limit`.
pub const DEFAULT_LIMIT: usize = 100;
pub const MAX_LIMIT: usize = 100_000;

/// What a tick asks, already read from the wire.
pub struct Tick<'a> {
    pub facts: &'a [FactInput],
    pub limit: Option<usize>,
    pub explain: bool,
    /// Add each match's full CP.
    pub include_cp: bool,
    pub scope: Scope,
    pub memory: Memory<'a>,
    /// The CP the robot runs, if any: the answer says whether to go on.
    pub executing: Option<&'a CpRef>,
    /// The robot's state and the reward statistics: the answer says what to start.
    pub state: Option<(AgentState, &'a RewardTable)>,
}

/// Why a running CP must stop (the study's rule).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Its end conditions all hold: it is done.
    EndConditionsHold,
    /// The situation it started in is gone.
    StartConditionsNoLongerHold,
    /// An operator disabled it.
    Disabled,
    /// It was deleted, or this service never had it.
    Deleted,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct ConditionTruth<'a> {
    #[schema(value_type = Condition)]
    pub condition: &'a Condition,
    /// Index of the first fact that satisfied the condition; `null`: none did.
    pub fact: Option<usize>,
}

/// One CP that holds, compact: the robot has the bodies of its memory already.
#[derive(Debug, Serialize, ToSchema)]
pub struct MatchItem<'a> {
    pub id: Uuid,
    pub cp_num: Option<u32>,
    #[schema(value_type = String)]
    pub name: &'a str,
    /// Ordering key, higher first: the preload, then the team's own CPs, then success,
    /// then fewer remaining rocks, then more conditions.
    pub score: f64,
    pub source: Source,
    pub end_conditions_hold: bool,
    /// With `include: ["cp"]`: the CP in full.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Option<crate::domain::Pattern>)]
    pub cp: Option<&'a RawValue>,
    /// With `explain`: per condition, the fact that satisfied it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub conditions: Option<Vec<ConditionTruth<'a>>>,
}

#[derive(Debug, Serialize, ToSchema)]
pub struct NearMiss<'a> {
    pub cp_id: Uuid,
    #[schema(value_type = String)]
    pub name: &'a str,
    pub conditions: Vec<ConditionTruth<'a>>,
}

/// A fact term no active CP uses, as compared (case folded, `<>` removed).
#[derive(Debug, Serialize, ToSchema)]
pub struct UnknownTerm {
    pub key: Key,
    pub value: String,
}

/// The answer to a tick.
#[derive(Debug, Serialize, ToSchema)]
pub struct TickAnswer<'a> {
    /// CPs that hold, best first, at most `limit`.
    pub matches: Vec<MatchItem<'a>>,
    /// How many CPs hold (before `limit`).
    pub total: usize,
    /// The store change the index reflects.
    pub index_seq: u64,
    pub scope: Scope,
    /// Fact terms that no active CP uses: they can never match.
    pub unknown: Vec<UnknownTerm>,
    /// With `explain`: CPs of which some condition held but not all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub near_misses: Option<Vec<NearMiss<'a>>>,
    /// With `executing_cp`: `continue` or `stop`; with `state`: `start <id>` or `none`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decision: Option<String>,
    /// With `decision: stop`: why.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stop_reason: Option<StopReason>,
    /// With `state`: n, mean and UCB of the first `limit` candidates, in match order.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decision_scores: Option<Vec<UcbScore>>,
}

fn truth<'a>(conditions: &'a [Condition], table: &[Option<usize>]) -> Vec<ConditionTruth<'a>> {
    conditions
        .iter()
        .zip(table)
        .map(|(condition, fact)| ConditionTruth {
            condition,
            fact: *fact,
        })
        .collect()
}

/// Whether the running CP goes on (the study's stop rule): it stops when it was
/// disabled or deleted, when its end conditions hold, or when its start conditions no
/// longer do.
pub fn keep_running(
    snapshot: &Snapshot,
    id: &Uuid,
    facts: &[super::NormFact],
) -> Result<(), StopReason> {
    let Some(entry) = snapshot.get(id) else {
        return Err(match snapshot.standing(id) {
            Some(Standing::Disabled) => StopReason::Disabled,
            _ => StopReason::Deleted,
        });
    };
    match snapshot.conditions_hold(entry, facts) {
        (_, true) => Err(StopReason::EndConditionsHold),
        (false, false) => Err(StopReason::StartConditionsNoLongerHold),
        (true, false) => Ok(()),
    }
}

/// Answers one tick against a snapshot of the index.
pub fn answer<'s>(
    snapshot: &'s Snapshot,
    tick: Tick<'_>,
) -> Result<TickAnswer<'s>, ValidationError> {
    let limit = tick.limit.unwrap_or(DEFAULT_LIMIT);
    if limit == 0 || limit > MAX_LIMIT {
        return Err(ValidationError::new(
            "limit",
            format!("must be 1..={MAX_LIMIT}"),
        ));
    }
    if let Some((agent, _)) = &tick.state {
        agent.validate("state")?;
    }
    let facts = normalize_facts(tick.facts)?;
    let executing = tick
        .executing
        .map(|cp| snapshot.resolve(cp, &tick.memory, "executing_cp"))
        .transpose()?;
    let found = snapshot.query(&facts, &tick.memory, tick.scope, tick.explain, limit);
    let (decision, stop_reason, decision_scores) = match (executing, &tick.state) {
        (Some(id), _) => match keep_running(snapshot, &id, &facts) {
            Ok(()) => (Some("continue".to_owned()), None, None),
            Err(reason) => (Some("stop".to_owned()), Some(reason), None),
        },
        (None, Some((agent, rewards))) => {
            let holding: Vec<Uuid> = found.hits.iter().map(|h| h.entry.pattern.id).collect();
            let scores = ucb_scores(&holding, rewards.get(&agent.key()));
            let decision =
                choose(&scores).map_or_else(|| "none".to_owned(), |cp| format!("start {cp}"));
            // The scores of the candidates returned, not of every CP that holds.
            (
                Some(decision),
                None,
                Some(scores.into_iter().take(limit).collect()),
            )
        }
        (None, None) => (None, None, None),
    };
    let matches = found
        .hits
        .iter()
        .take(limit)
        .map(|hit| MatchItem {
            id: hit.entry.pattern.id,
            cp_num: hit.entry.pattern.content.cp_num,
            name: hit.entry.pattern.content.name.as_str(),
            score: hit.score,
            source: hit.source,
            end_conditions_hold: hit.end_conditions_hold,
            cp: tick.include_cp.then_some(&*hit.entry.json),
            conditions: hit
                .truth
                .as_ref()
                .map(|t: &TruthTable| truth(&hit.entry.pattern.content.situation, t)),
        })
        .collect();
    let near_misses = tick.explain.then(|| {
        found
            .near_misses
            .iter()
            .map(|(entry, table)| NearMiss {
                cp_id: entry.pattern.id,
                name: entry.pattern.content.name.as_str(),
                conditions: truth(&entry.pattern.content.situation, table),
            })
            .collect()
    });
    let unknown = snapshot
        .unknown_terms(&facts)
        .into_iter()
        .map(|(key, value)| UnknownTerm { key, value })
        .collect();
    Ok(TickAnswer {
        matches,
        total: found.hits.len(),
        index_seq: snapshot.seq,
        scope: tick.scope,
        unknown,
        near_misses,
        decision,
        stop_reason,
        decision_scores,
    })
}
