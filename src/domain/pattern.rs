//! The CP aggregate as stored and as every endpoint returns it.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use uuid::Uuid;

use super::{Text, ValidationError};

/// MATRX lets a CP have at most five steps.
pub const MAX_STEPS: usize = 5;
/// Bound on conditions per situation; the study's largest has 4.
pub const MAX_CONDITIONS: usize = 16;

/// One thing that must hold: any of an object, a location and an actor.
/// In the situation all conditions must hold for the CP to apply.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Condition {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = "Large rock")]
    pub object: Option<Text>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = "Top of rock pile")]
    pub location: Option<Text>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = "Human")]
    pub actor: Option<Text>,
}

impl Condition {
    pub fn is_empty(&self) -> bool {
        self.object.is_none() && self.location.is_none() && self.actor.is_none()
    }

    /// Later values win, as the paper flattened a situation into one node.
    fn overlay(&mut self, later: &Condition) {
        if later.object.is_some() {
            self.object.clone_from(&later.object);
        }
        if later.location.is_some() {
            self.location.clone_from(&later.location);
        }
        if later.actor.is_some() {
            self.actor.clone_from(&later.actor);
        }
    }

    /// The paper's flattened view of a list of conditions.
    pub fn flatten(conditions: &[Condition]) -> Condition {
        let mut flat = Condition::default();
        for condition in conditions {
            flat.overlay(condition);
        }
        flat
    }

    /// Each subject its own condition: one naming both an object and an actor becomes
    /// "the object is there" and "the actor is there" (ARCHITECTURE.md, "Boxes"), since
    /// no robot reports one thing that is both. Older stores kept such conditions; they
    /// are read through this too, so stored CPs follow the rule without a re-import.
    pub fn one_subject_each(conditions: Vec<Condition>) -> Vec<Condition> {
        if !conditions
            .iter()
            .any(|c| c.object.is_some() && c.actor.is_some())
        {
            return conditions;
        }
        let mut out = Vec::with_capacity(conditions.len() + 1);
        for condition in conditions {
            let (Some(object), Some(actor)) = (condition.object.clone(), condition.actor.clone())
            else {
                out.push(condition);
                continue;
            };
            out.push(Condition {
                object: Some(object),
                location: condition.location.clone(),
                actor: None,
            });
            let actor = Condition {
                object: None,
                location: condition.location,
                actor: Some(actor),
            };
            // A box with two objects and an actor gave the actor to both.
            if !out.contains(&actor) {
                out.push(actor);
            }
        }
        out
    }
}

/// Reads stored conditions under today's rule ([`Condition::one_subject_each`]).
fn conditions_one_subject_each<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<Vec<Condition>, D::Error> {
    Vec::<Condition>::deserialize(deserializer).map(Condition::one_subject_each)
}

/// What a human or the robot does in one step: an action template such as
/// `Pick up <object> in <location>` with the items that fill it.
///
/// `action` may be absent: one study CP has a robot step with only an object and a
/// location, and the learning pipeline keeps it as a node, as the paper did.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Action {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(example = "Pick up <object> in <location>")]
    pub action: Option<Text>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<Text>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub location: Option<Text>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor: Option<Text>,
}

impl Action {
    pub fn is_empty(&self) -> bool {
        self.action.is_none()
            && self.object.is_none()
            && self.location.is_none()
            && self.actor.is_none()
    }
}

/// Step k of a CP: what the human and what the robot do (either may be absent).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Step {
    #[serde(default)]
    pub human: Option<Action>,
    #[serde(default)]
    pub robot: Option<Action>,
}

impl Step {
    pub fn is_empty(&self) -> bool {
        self.human.is_none() && self.robot.is_none()
    }
}

/// How the round in which the CP was used ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Outcome {
    /// Ticks the round took (3000 is the MATRX time-out).
    pub time_elapsed: u32,
    /// Ticks the CP stayed in use (0 when unknown).
    #[serde(default)]
    pub ticks_lasted: u32,
    pub remaining_rocks: u32,
    pub victim_harm: u32,
    /// Whether the round was won; the study defines it as no rocks remaining.
    pub success: bool,
}

/// Largest `round` or `cp_num`: the contract's integers are 32-bit signed, as
/// JanusGraph stores them, so both stores accept the same range.
pub const MAX_INTEGER: u32 = i32::MAX as u32;

/// `value`, when given, within the contract's integer range.
pub fn check_integer(field: &str, value: Option<u32>) -> Result<(), ValidationError> {
    match value {
        Some(v) if v > MAX_INTEGER => Err(ValidationError::new(
            field,
            format!("must be at most {MAX_INTEGER}"),
        )),
        _ => Ok(()),
    }
}

/// Upper bound for any tick or harm figure: generous, but keeps the normalised
/// features of the learning code finite and meaningful.
pub const MAX_OUTCOME_VALUE: u32 = 10_000_000;

impl Outcome {
    pub fn validate(&self, field: &str) -> Result<(), ValidationError> {
        for (name, value) in [
            ("time_elapsed", self.time_elapsed),
            ("ticks_lasted", self.ticks_lasted),
            ("remaining_rocks", self.remaining_rocks),
            ("victim_harm", self.victim_harm),
        ] {
            if value > MAX_OUTCOME_VALUE {
                return Err(ValidationError::new(
                    format!("{field}.{name}"),
                    format!("must be at most {MAX_OUTCOME_VALUE}"),
                ));
            }
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Active,
    Disabled,
    /// Stored by a robot and waiting for an operator (`cps.robot_writes = "pending"`):
    /// in its own team's memory only until enabled.
    Pending,
}

impl Status {
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Active => "active",
            Status::Disabled => "disabled",
            Status::Pending => "pending",
        }
    }

    pub fn parse(raw: &str) -> Option<Self> {
        match raw {
            "active" => Some(Status::Active),
            "disabled" => Some(Status::Disabled),
            "pending" => Some(Status::Pending),
            _ => None,
        }
    }
}

/// Everything about a CP that a client supplies (or the importer reads).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct PatternContent {
    /// The source's CP number (the study's `cp_num`), unique when present.
    #[schema(maximum = 2147483647)]
    pub cp_num: Option<u32>,
    #[schema(example = "Pick up large rock")]
    pub name: Text,
    #[schema(example = "4081")]
    pub participant: Option<Text>,
    #[schema(minimum = 1, maximum = 2147483647)]
    pub round: Option<u32>,
    pub event_time: Option<DateTime<Utc>>,
    #[serde(deserialize_with = "conditions_one_subject_each")]
    pub situation: Vec<Condition>,
    /// The paper's one-node view of the situation (later items win); the learning
    /// code embeds it. Derived from `situation`, or from the raw boxes on import.
    pub situation_flat: Condition,
    #[serde(deserialize_with = "conditions_one_subject_each")]
    pub end_conditions: Vec<Condition>,
    pub steps: Vec<Step>,
    pub outcome: Option<Outcome>,
}

impl PatternContent {
    /// Checks the invariants every stored CP keeps and normalises the step list
    /// (trailing empty steps carry nothing and are dropped).
    pub fn validated(mut self) -> Result<Self, ValidationError> {
        while self.steps.last().is_some_and(Step::is_empty) {
            self.steps.pop();
        }
        self.situation = Condition::one_subject_each(std::mem::take(&mut self.situation));
        self.end_conditions = Condition::one_subject_each(std::mem::take(&mut self.end_conditions));
        if self.situation.is_empty() {
            return Err(ValidationError::new(
                "situation",
                "a CP needs at least one condition",
            ));
        }
        check_conditions(&self.situation, "situation")?;
        check_conditions(&self.end_conditions, "end_conditions")?;
        if self.steps.len() > MAX_STEPS {
            return Err(ValidationError::new(
                "steps",
                format!("at most {MAX_STEPS} steps (got {})", self.steps.len()),
            ));
        }
        if self.steps.is_empty() {
            return Err(ValidationError::new(
                "steps",
                "a CP needs at least one action",
            ));
        }
        for (k, step) in self.steps.iter().enumerate() {
            for (who, action) in [("human", &step.human), ("robot", &step.robot)] {
                if action.as_ref().is_some_and(Action::is_empty) {
                    return Err(ValidationError::new(
                        format!("steps[{k}].{who}"),
                        "an action needs at least one of action, object, location, actor (or null)",
                    ));
                }
            }
        }
        if let Some(outcome) = &self.outcome {
            outcome.validate("outcome")?;
        }
        if self.round == Some(0) {
            return Err(ValidationError::new("round", "rounds count from 1"));
        }
        check_integer("round", self.round)?;
        check_integer("cp_num", self.cp_num)?;
        Ok(self)
    }

    /// Recomputes the flattened situation after the conditions changed.
    pub fn reflatten(&mut self) {
        self.situation_flat = Condition::flatten(&self.situation);
    }
}

fn check_conditions(conditions: &[Condition], field: &str) -> Result<(), ValidationError> {
    if conditions.len() > MAX_CONDITIONS {
        return Err(ValidationError::new(
            field,
            format!(
                "at most {MAX_CONDITIONS} conditions (got {})",
                conditions.len()
            ),
        ));
    }
    for (i, condition) in conditions.iter().enumerate() {
        if condition.is_empty() {
            return Err(ValidationError::new(
                format!("{field}[{i}]"),
                "a condition needs at least one of object, location, actor",
            ));
        }
    }
    Ok(())
}

/// A stored CP: service identity and status around its content.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub struct Pattern {
    pub id: Uuid,
    pub status: Status,
    /// Why the CP was last disabled or enabled.
    pub status_reason: Option<String>,
    /// Raised by every change; `PATCH` needs it in `If-Match`.
    pub version: u64,
    pub created_at: DateTime<Utc>,
    pub updated_at: DateTime<Utc>,
    /// The robot episode the CP was defined in, if any.
    pub episode_id: Option<Uuid>,
    #[serde(flatten)]
    pub content: PatternContent,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(s: &str) -> Option<Text> {
        Some(Text::parse(s, "t").unwrap())
    }

    fn content() -> PatternContent {
        PatternContent {
            cp_num: None,
            name: Text::parse("n", "name").unwrap(),
            participant: None,
            round: Some(1),
            event_time: None,
            situation: vec![Condition {
                object: text("Large rock"),
                ..Default::default()
            }],
            situation_flat: Condition::default(),
            end_conditions: vec![],
            steps: vec![Step {
                human: None,
                robot: Some(Action {
                    action: text("Pick up <object> in <location>"),
                    ..Default::default()
                }),
            }],
            outcome: None,
        }
    }

    #[test]
    fn flatten_lets_later_items_win() {
        let conditions = vec![
            Condition {
                object: text("Small rock"),
                location: text("A"),
                actor: None,
            },
            Condition {
                object: text("Large rock"),
                location: None,
                actor: text("Human"),
            },
        ];
        let flat = Condition::flatten(&conditions);
        assert_eq!(flat.object, text("Large rock"));
        assert_eq!(flat.location, text("A"));
        assert_eq!(flat.actor, text("Human"));
    }

    #[test]
    fn an_object_and_an_actor_are_two_conditions_at_the_same_location() {
        let both = |object: &str, actor: &str| Condition {
            object: text(object),
            location: text("Top of rock pile"),
            actor: text(actor),
        };
        let at = |object: Option<&str>, actor: Option<&str>| Condition {
            object: object.and_then(text),
            location: text("Top of rock pile"),
            actor: actor.and_then(text),
        };
        let mut c = content();
        c.situation = vec![both("Large rock", "Robot"), both("Small rock", "Robot")];
        let c = c.validated().unwrap();
        assert_eq!(
            c.situation,
            vec![
                at(Some("Large rock"), None),
                at(None, Some("Robot")),
                at(Some("Small rock"), None),
            ]
        );
        // A CP stored before the rule is read under it.
        let mut stored = serde_json::to_value(content()).unwrap();
        stored["situation"] = serde_json::to_value(vec![both("Large rock", "Robot")]).unwrap();
        stored["end_conditions"] = stored["situation"].clone();
        let read: PatternContent = serde_json::from_value(stored).unwrap();
        let want = vec![at(Some("Large rock"), None), at(None, Some("Robot"))];
        assert_eq!(read.situation, want);
        assert_eq!(read.end_conditions, want);
    }

    #[test]
    fn trailing_empty_steps_are_dropped_but_inner_ones_kept() {
        let mut c = content();
        c.steps.insert(0, Step::default());
        c.steps.push(Step::default());
        c.steps.push(Step::default());
        let c = c.validated().unwrap();
        assert_eq!(c.steps.len(), 2);
        assert!(c.steps[0].is_empty());
    }

    #[test]
    fn invariants_name_the_field() {
        let mut c = content();
        c.situation.clear();
        assert_eq!(c.validated().unwrap_err().field, "situation");

        let mut c = content();
        c.steps = vec![c.steps[0].clone(); 6];
        assert_eq!(c.validated().unwrap_err().field, "steps");

        let mut c = content();
        c.situation.push(Condition::default());
        assert_eq!(c.validated().unwrap_err().field, "situation[1]");

        let mut c = content();
        c.steps[0].human = Some(Action::default());
        assert_eq!(c.validated().unwrap_err().field, "steps[0].human");

        let mut c = content();
        c.situation = vec![c.situation[0].clone(); 17];
        assert_eq!(c.validated().unwrap_err().field, "situation");

        let mut c = content();
        c.round = Some(0);
        assert_eq!(c.validated().unwrap_err().field, "round");

        let mut c = content();
        c.round = Some(MAX_INTEGER + 1);
        assert_eq!(c.validated().unwrap_err().field, "round");

        let mut c = content();
        c.cp_num = Some(MAX_INTEGER + 1);
        assert_eq!(c.validated().unwrap_err().field, "cp_num");

        let mut c = content();
        (c.round, c.cp_num) = (Some(MAX_INTEGER), Some(MAX_INTEGER));
        assert!(c.validated().is_ok());
    }
}
