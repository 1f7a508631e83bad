//! The in-memory index the tick path reads: every active CP, its conditions as
//! interned symbols, and an inverted list so a tick looks only at CPs that can hold.
//!
//! A CP holds when each of its conditions is satisfied by one fact (ARCHITECTURE.md,
//! "Conditions"). Each CP is filed under one `(key, value)` that some condition of it names
//! (the rarest one): any fact set that makes the CP hold contains a fact carrying that
//! value, so looking up the facts' values finds every CP that can hold.
//!
//! Besides the active CPs it knows every disabled and recently deleted one by id,
//! cp_num and name, so a robot running one learns why it must stop.

use std::collections::{HashMap, HashSet};
use std::sync::{Arc, RwLock};

use serde_json::value::RawValue;
use uuid::Uuid;

use serde::Serialize;
use utoipa::ToSchema;

use super::facts::NormFact;
use crate::domain::{Condition, CpRef, Pattern, Status, ValidationError, normalize};

type Sym = u32;
/// A string the index has never seen: no condition names it.
const UNKNOWN: Sym = Sym::MAX;

/// Which key of a fact a term came in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Key {
    Object,
    Location,
    Actor,
}

#[derive(Debug, Clone, Copy, Default)]
struct SymCondition {
    object: Option<Sym>,
    location: Option<Sym>,
    actor: Option<Sym>,
}

/// A tick's fact with its strings replaced by symbols.
#[derive(Debug, Default)]
struct SymFact {
    object: Option<Sym>,
    locations: Option<Vec<Sym>>,
    actor: Option<Sym>,
}

impl SymCondition {
    /// The fact carries every key the condition names, with an equal value (a list
    /// location: the condition's location is one of the names).
    fn held_by(&self, fact: &SymFact) -> bool {
        self.object.is_none_or(|o| fact.object == Some(o))
            && self
                .location
                .is_none_or(|l| fact.locations.as_ref().is_some_and(|ls| ls.contains(&l)))
            && self.actor.is_none_or(|a| fact.actor == Some(a))
    }

    fn keys(&self) -> impl Iterator<Item = (Key, Sym)> {
        [
            self.object.map(|s| (Key::Object, s)),
            self.location.map(|s| (Key::Location, s)),
            self.actor.map(|s| (Key::Actor, s)),
        ]
        .into_iter()
        .flatten()
    }
}

/// One active CP as the tick path sees it.
pub struct Entry {
    pub pattern: Arc<Pattern>,
    /// The CP's JSON, serialised once when the index is built.
    pub json: Arc<RawValue>,
    conditions: Vec<SymCondition>,
    end_conditions: Vec<SymCondition>,
    /// Waiting for an operator: it matches for its own team only.
    pending: bool,
}

impl Entry {
    /// `(success, remaining rocks)` of the CP's outcome; CPs without one rank last.
    fn outcome_rank(&self) -> (u8, u32) {
        match &self.pattern.content.outcome {
            Some(o) => (1 + u8::from(o.success), o.remaining_rocks),
            None => (0, u32::MAX),
        }
    }

    /// Ordering key, higher first: the preload, then the team's own CPs, then success,
    /// then fewer remaining rocks, then more conditions. Returned to clients as `score`.
    fn score(&self, source: Source) -> f64 {
        let (class, rocks) = self.outcome_rank();
        let rocks_part = if class == 0 {
            0.0
        } else {
            f64::from(9_999 - rocks.min(9_999)) + 1.0
        };
        let source_rank = match source {
            Source::Preload => 2.0,
            Source::Own => 1.0,
            Source::Other => 0.0,
        };
        source_rank * 1e9
            + f64::from(class) * 1e7
            + rocks_part * 100.0
            + self.conditions.len() as f64
    }

    fn source(&self, memory: &Memory<'_>) -> Source {
        if memory.preload.contains(&self.pattern.id) {
            Source::Preload
        } else if memory.participant.is_some()
            && self
                .pattern
                .content
                .participant
                .as_ref()
                .map(|p| p.as_str())
                == memory.participant
        {
            Source::Own
        } else {
            Source::Other
        }
    }
}

/// Where a matching CP comes from, seen from the robot asking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// Handed over at episode start (or pinned, outside an episode).
    Preload,
    /// Written by the episode's own participant (team), in any of its episodes.
    Own,
    /// Another team's: matched only with `scope: all`.
    Other,
}

/// The robot's memory: what the study's robot matched (ARCHITECTURE.md, "The robot's memory").
#[derive(Debug, Clone, Copy)]
pub struct Memory<'a> {
    pub preload: &'a HashSet<Uuid>,
    /// The episode's participant (team); `None` outside an episode.
    pub participant: Option<&'a str>,
}

/// Which CPs a tick is matched against.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    /// The preload plus the team's own active CPs.
    #[default]
    Memory,
    /// Every active CP.
    All,
}

/// What the index knows of a CP that is not active, or of any CP by number and name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Standing {
    Active,
    Pending,
    Disabled,
    Deleted,
}

/// A CP as name and number lookups see it, whatever its standing.
struct Known {
    participant: Option<String>,
    standing: Standing,
}

/// Which fact satisfied each condition of a CP (`None`: no fact did).
pub type TruthTable = Vec<Option<usize>>;

pub struct Hit<'a> {
    pub entry: &'a Entry,
    pub score: f64,
    pub source: Source,
    /// Filled for the first `detailed` hits only (see [`Snapshot::query`]).
    pub end_conditions_hold: bool,
    pub truth: Option<TruthTable>,
}

/// The answer of one query against a snapshot.
pub struct Matches<'a> {
    /// Every CP that holds, best first (not cut by the limit).
    pub hits: Vec<Hit<'a>>,
    /// With `explain`: the first `detailed` CPs of which some but not all conditions hold.
    pub near_misses: Vec<(&'a Entry, TruthTable)>,
}

/// An immutable view of the active CPs; swapped whole when the store changes.
#[derive(Default)]
pub struct Snapshot {
    /// The store's change counter this snapshot reflects.
    pub seq: u64,
    entries: Vec<Entry>,
    by_id: HashMap<Uuid, usize>,
    symbols: HashMap<String, Sym>,
    postings: HashMap<(Key, Sym), Vec<u32>>,
    /// Every `(key, term)` some active CP's conditions or end conditions use.
    used: HashSet<(Key, Sym)>,
    known: HashMap<Uuid, Known>,
    by_cp_num: HashMap<u32, Uuid>,
    /// Normalised name → ids, newest first.
    by_name: HashMap<String, Vec<Uuid>>,
}

fn intern(symbols: &mut HashMap<String, Sym>, raw: &str) -> Sym {
    let next = symbols.len() as Sym;
    *symbols.entry(crate::domain::normalize(raw)).or_insert(next)
}

fn sym_conditions(
    symbols: &mut HashMap<String, Sym>,
    conditions: &[Condition],
) -> Vec<SymCondition> {
    conditions
        .iter()
        .map(|c| SymCondition {
            object: c.object.as_ref().map(|t| intern(symbols, t.as_str())),
            location: c.location.as_ref().map(|t| intern(symbols, t.as_str())),
            actor: c.actor.as_ref().map(|t| intern(symbols, t.as_str())),
        })
        .collect()
}

impl Snapshot {
    /// Indexes the active CPs among `patterns`, and the pending ones for their own team
    /// only (disabled ones never match).
    pub fn build<'a>(seq: u64, patterns: impl IntoIterator<Item = &'a Arc<Pattern>>) -> Self {
        Self::build_with_deleted(seq, patterns, [])
    }

    /// As [`Snapshot::build`], also knowing CPs deleted lately (so a robot running
    /// one is told it was deleted, by whatever name it knows it).
    pub fn build_with_deleted<'a>(
        seq: u64,
        patterns: impl IntoIterator<Item = &'a Arc<Pattern>>,
        deleted: impl IntoIterator<Item = &'a Arc<Pattern>>,
    ) -> Self {
        let mut symbols = HashMap::new();
        let mut entries = Vec::new();
        let mut known = HashMap::new();
        let mut named: Vec<(&Arc<Pattern>, Standing)> = Vec::new();
        for pattern in deleted {
            named.push((pattern, Standing::Deleted));
        }
        for pattern in patterns {
            let standing = match pattern.status {
                Status::Active => Standing::Active,
                Status::Pending => Standing::Pending,
                Status::Disabled => Standing::Disabled,
            };
            named.push((pattern, standing));
            if pattern.status == Status::Disabled || pattern.content.situation.is_empty() {
                continue;
            }
            let Ok(json) = serde_json::value::to_raw_value(pattern.as_ref()) else {
                continue;
            };
            entries.push(Entry {
                conditions: sym_conditions(&mut symbols, &pattern.content.situation),
                end_conditions: sym_conditions(&mut symbols, &pattern.content.end_conditions),
                pattern: pattern.clone(),
                json: Arc::from(json),
                pending: pattern.status == Status::Pending,
            });
        }
        // Stable answers regardless of map order: sort by creation, then id.
        entries.sort_by(|a, b| {
            (a.pattern.created_at, a.pattern.id).cmp(&(b.pattern.created_at, b.pattern.id))
        });
        let mut frequency: HashMap<(Key, Sym), usize> = HashMap::new();
        for entry in &entries {
            let keys: HashSet<(Key, Sym)> = entry
                .conditions
                .iter()
                .flat_map(SymCondition::keys)
                .collect();
            for key in keys {
                *frequency.entry(key).or_default() += 1;
            }
        }
        let mut postings: HashMap<(Key, Sym), Vec<u32>> = HashMap::new();
        for (i, entry) in entries.iter().enumerate() {
            let anchor = entry
                .conditions
                .iter()
                .flat_map(SymCondition::keys)
                .min_by_key(|k| frequency.get(k).copied().unwrap_or(0));
            if let Some(anchor) = anchor {
                postings.entry(anchor).or_default().push(i as u32);
            }
        }
        let by_id = entries
            .iter()
            .enumerate()
            .map(|(i, e)| (e.pattern.id, i))
            .collect();
        let mut used = HashSet::new();
        for entry in &entries {
            for condition in entry.conditions.iter().chain(&entry.end_conditions) {
                used.extend(condition.keys());
            }
        }
        // Newest first, so a name used twice finds the latest CP.
        named.sort_by_key(|(p, _)| std::cmp::Reverse((p.created_at, p.id)));
        let mut by_cp_num = HashMap::new();
        let mut by_name: HashMap<String, Vec<Uuid>> = HashMap::new();
        for (pattern, standing) in named {
            if known.contains_key(&pattern.id) {
                continue;
            }
            if let Some(num) = pattern.content.cp_num {
                by_cp_num.entry(num).or_insert(pattern.id);
            }
            by_name
                .entry(normalize(pattern.content.name.as_str()))
                .or_default()
                .push(pattern.id);
            known.insert(
                pattern.id,
                Known {
                    participant: pattern
                        .content
                        .participant
                        .as_ref()
                        .map(|p| p.as_str().to_owned()),
                    standing,
                },
            );
        }
        Self {
            seq,
            entries,
            by_id,
            symbols,
            postings,
            used,
            known,
            by_cp_num,
            by_name,
        }
    }

    /// Whether the CP is active, disabled or deleted lately; `None`: never known here.
    pub fn standing(&self, id: &Uuid) -> Option<Standing> {
        self.known.get(id).map(|k| k.standing)
    }

    /// The CP a request names. An id is taken as it is; a cp_num must be known; a name
    /// is looked up in the robot's memory: the preload first, then the team's newest.
    pub fn resolve(
        &self,
        cp: &CpRef,
        memory: &Memory<'_>,
        field: &str,
    ) -> Result<Uuid, ValidationError> {
        match cp {
            CpRef::Id(id) => Ok(*id),
            CpRef::Num(num) => self
                .by_cp_num
                .get(num)
                .copied()
                .ok_or_else(|| ValidationError::new(field, format!("no CP with cp_num {num}"))),
            CpRef::Name(name) => {
                let ids = self
                    .by_name
                    .get(&normalize(name))
                    .map_or(&[][..], Vec::as_slice);
                let in_preload = ids.iter().find(|id| memory.preload.contains(id));
                let own = || {
                    ids.iter().find(|id| {
                        memory.participant.is_some()
                            && self.known.get(id).and_then(|k| k.participant.as_deref())
                                == memory.participant
                    })
                };
                in_preload.or_else(own).copied().ok_or_else(|| {
                    ValidationError::new(
                        field,
                        format!("no CP named `{name}` in this episode's memory (the preload and the team's own CPs); name it by id or cp_num"),
                    )
                })
            }
        }
    }

    /// The terms of these facts that no active CP uses: a world translated into other
    /// words than the CPs' (MATRX object ids such as `large1`) shows here at once.
    pub fn unknown_terms(&self, facts: &[NormFact]) -> Vec<(Key, String)> {
        let mut unknown: Vec<(Key, String)> = Vec::new();
        let mut note = |key: Key, term: &str| {
            let known = self
                .symbols
                .get(term)
                .is_some_and(|sym| self.used.contains(&(key, *sym)));
            if !known && !unknown.iter().any(|(k, t)| *k == key && t == term) {
                unknown.push((key, term.to_owned()));
            }
        };
        for fact in facts {
            if let Some(object) = &fact.object {
                note(Key::Object, object);
            }
            for location in fact.locations.iter().flatten() {
                note(Key::Location, location);
            }
            if let Some(actor) = &fact.actor {
                note(Key::Actor, actor);
            }
        }
        unknown
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn get(&self, id: &Uuid) -> Option<&Entry> {
        self.by_id.get(id).map(|&i| &self.entries[i])
    }

    fn sym(&self, norm: &str) -> Sym {
        self.symbols.get(norm).copied().unwrap_or(UNKNOWN)
    }

    fn sym_facts(&self, facts: &[NormFact]) -> Vec<SymFact> {
        facts
            .iter()
            .map(|f| SymFact {
                object: f.object.as_deref().map(|s| self.sym(s)),
                locations: f
                    .locations
                    .as_ref()
                    .map(|ls| ls.iter().map(|s| self.sym(s)).collect()),
                actor: f.actor.as_deref().map(|s| self.sym(s)),
            })
            .collect()
    }

    fn all_hold(conditions: &[SymCondition], facts: &[SymFact]) -> bool {
        !conditions.is_empty()
            && conditions
                .iter()
                .all(|c| facts.iter().any(|f| c.held_by(f)))
    }

    fn truth(conditions: &[SymCondition], facts: &[SymFact]) -> TruthTable {
        conditions
            .iter()
            .map(|c| facts.iter().position(|f| c.held_by(f)))
            .collect()
    }

    /// Whether the CP's (start conditions, end conditions) all hold for these facts; a
    /// CP without end conditions never has them hold. The facts are looked up once for both.
    pub fn conditions_hold(&self, entry: &Entry, facts: &[NormFact]) -> (bool, bool) {
        let facts = self.sym_facts(facts);
        (
            Self::all_hold(&entry.conditions, &facts),
            Self::all_hold(&entry.end_conditions, &facts),
        )
    }

    /// Every active CP in `scope` that holds for `facts`, best first: the preload (the
    /// episode's, or the operator's pins outside one), then the team's own, then the
    /// rest. Only the first `detailed` hits get their end conditions (and with `explain`
    /// their truth table) evaluated: the answer shows no more than that.
    pub fn query(
        &self,
        facts: &[NormFact],
        memory: &Memory<'_>,
        scope: Scope,
        explain: bool,
        detailed: usize,
    ) -> Matches<'_> {
        let facts = self.sym_facts(facts);
        let mut candidates: Vec<u32> = Vec::new();
        let mut lookup = |key: Key, sym: Sym| {
            if sym != UNKNOWN
                && let Some(list) = self.postings.get(&(key, sym))
            {
                candidates.extend_from_slice(list);
            }
        };
        for fact in &facts {
            if let Some(o) = fact.object {
                lookup(Key::Object, o);
            }
            for &l in fact.locations.iter().flatten() {
                lookup(Key::Location, l);
            }
            if let Some(a) = fact.actor {
                lookup(Key::Actor, a);
            }
        }
        candidates.sort_unstable();
        candidates.dedup();
        // (score, index, source) of every CP that holds.
        let mut holding: Vec<(f64, u32, Source)> = Vec::new();
        let mut near_misses = Vec::new();
        for i in candidates {
            let entry = &self.entries[i as usize];
            let source = entry.source(memory);
            if (scope == Scope::Memory || entry.pending) && source == Source::Other {
                continue;
            }
            if Self::all_hold(&entry.conditions, &facts) {
                holding.push((entry.score(source), i, source));
            } else if explain && near_misses.len() < detailed {
                near_misses.push((entry, Self::truth(&entry.conditions, &facts)));
            }
        }
        // Equal scores keep index (creation) order.
        holding.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let hits = holding
            .into_iter()
            .enumerate()
            .map(|(rank, (score, i, source))| {
                let entry = &self.entries[i as usize];
                let detail = rank < detailed;
                Hit {
                    entry,
                    score,
                    source,
                    end_conditions_hold: detail && Self::all_hold(&entry.end_conditions, &facts),
                    truth: (detail && explain).then(|| Self::truth(&entry.conditions, &facts)),
                }
            })
            .collect();
        Matches { hits, near_misses }
    }
}

/// The current snapshot, replaced atomically; readers never wait for a rebuild.
#[derive(Default)]
pub struct MatchIndex {
    current: RwLock<Arc<Snapshot>>,
}

impl MatchIndex {
    pub fn snapshot(&self) -> Arc<Snapshot> {
        self.current
            .read()
            .map(|s| s.clone())
            .unwrap_or_else(|poisoned| poisoned.into_inner().clone())
    }

    pub fn replace(&self, snapshot: Snapshot) {
        let snapshot = Arc::new(snapshot);
        match self.current.write() {
            Ok(mut guard) => *guard = snapshot,
            Err(poisoned) => *poisoned.into_inner() = snapshot,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::{Action, Outcome, PatternContent, Step, Text};

    fn t(s: &str) -> Option<Text> {
        Some(Text::parse(s, "t").unwrap())
    }

    fn cp(situation: Vec<Condition>, outcome: Option<Outcome>) -> Arc<Pattern> {
        Arc::new(Pattern {
            id: Uuid::new_v4(),
            status: Status::Active,
            status_reason: None,
            version: 1,
            created_at: chrono::Utc::now(),
            updated_at: chrono::Utc::now(),
            episode_id: None,
            content: PatternContent {
                cp_num: None,
                name: Text::parse("n", "n").unwrap(),
                participant: None,
                round: None,
                event_time: None,
                situation,
                situation_flat: Condition::default(),
                end_conditions: vec![],
                steps: vec![Step {
                    human: None,
                    robot: Some(Action {
                        action: t("Pick up"),
                        ..Default::default()
                    }),
                }],
                outcome,
            },
        })
    }

    fn everyone(preload: &HashSet<Uuid>) -> Memory<'_> {
        Memory {
            preload,
            participant: None,
        }
    }

    fn cond(object: Option<&str>, location: Option<&str>, actor: Option<&str>) -> Condition {
        Condition {
            object: object.and_then(t),
            location: location.and_then(t),
            actor: actor.and_then(t),
        }
    }

    fn fact(object: Option<&str>, locations: Option<&[&str]>, actor: Option<&str>) -> NormFact {
        NormFact {
            object: object.map(crate::domain::normalize),
            locations: locations.map(|ls| ls.iter().map(|l| crate::domain::normalize(l)).collect()),
            actor: actor.map(crate::domain::normalize),
        }
    }

    #[test]
    fn a_fact_must_carry_every_key_and_all_conditions_must_hold() {
        let both = cp(
            vec![
                cond(Some("Large rock"), Some("Top of rock pile"), None),
                cond(None, Some("<Left> side of field"), Some("Human")),
            ],
            None,
        );
        let snapshot = Snapshot::build(1, [&both]);
        let none = HashSet::new();
        let rock = fact(
            Some("large ROCK"),
            Some(&["Rock pile", "Top of rock pile"]),
            None,
        );
        let human = fact(None, Some(&["Left side of field"]), Some("Human"));
        assert_eq!(
            snapshot
                .query(
                    &[rock.clone(), human.clone()],
                    &everyone(&none),
                    Scope::All,
                    false,
                    usize::MAX
                )
                .hits
                .len(),
            1
        );
        // One condition alone is not enough.
        assert!(
            snapshot
                .query(
                    std::slice::from_ref(&rock),
                    &everyone(&none),
                    Scope::All,
                    false,
                    usize::MAX
                )
                .hits
                .is_empty()
        );
        // The rock fact without a location does not satisfy a condition naming one.
        let bare_rock = fact(Some("Large rock"), None, None);
        let m = snapshot.query(
            &[bare_rock, human],
            &everyone(&none),
            Scope::All,
            true,
            usize::MAX,
        );
        assert!(m.hits.is_empty());
        assert_eq!(m.near_misses[0].1, vec![None, Some(1)]);
    }

    #[test]
    fn ranking_puts_preferred_then_success_then_fewer_rocks_then_specificity() {
        let outcome = |success, rocks| {
            Some(Outcome {
                time_elapsed: 1,
                ticks_lasted: 0,
                remaining_rocks: rocks,
                victim_harm: 0,
                success,
            })
        };
        let rock = cond(Some("Large rock"), None, None);
        let human = cond(None, None, Some("Human"));
        let failed_few = cp(vec![rock.clone()], outcome(false, 2));
        let failed_many = cp(vec![rock.clone()], outcome(false, 9));
        let won = cp(vec![rock.clone()], outcome(true, 0));
        let won_specific = cp(vec![rock.clone(), human.clone()], outcome(true, 0));
        let unknown = cp(vec![rock.clone()], None);
        let pinned = cp(vec![rock.clone()], None);
        let all = [
            &failed_few,
            &failed_many,
            &won,
            &won_specific,
            &unknown,
            &pinned,
        ];
        let snapshot = Snapshot::build(1, all);
        let preferred: HashSet<Uuid> = [pinned.id].into();
        let facts = [
            fact(Some("Large rock"), None, None),
            fact(None, None, Some("human")),
        ];
        let order: Vec<Uuid> = snapshot
            .query(&facts, &everyone(&preferred), Scope::All, false, usize::MAX)
            .hits
            .iter()
            .map(|h| h.entry.pattern.id)
            .collect();
        assert_eq!(
            order,
            vec![
                pinned.id,
                won_specific.id,
                won.id,
                failed_few.id,
                failed_many.id,
                unknown.id
            ]
        );
    }

    #[test]
    fn unknown_strings_and_disabled_cps_never_match() {
        let mut disabled = (*cp(vec![cond(Some("Large rock"), None, None)], None)).clone();
        disabled.status = Status::Disabled;
        let snapshot = Snapshot::build(1, [&Arc::new(disabled)]);
        assert!(snapshot.is_empty());
        let active = cp(vec![cond(Some("Large rock"), None, None)], None);
        let snapshot = Snapshot::build(1, [&active]);
        let facts = [fact(Some("Purple rock"), Some(&["Nowhere"]), Some("Alien"))];
        assert!(
            snapshot
                .query(
                    &facts,
                    &everyone(&HashSet::new()),
                    Scope::All,
                    false,
                    usize::MAX
                )
                .hits
                .is_empty()
        );
    }
}
