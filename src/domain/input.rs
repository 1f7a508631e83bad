//! The service's own input shape for a CP, the partial update, and the entry point
//! that accepts either this shape or the study/MATRX box format.

use chrono::{DateTime, Utc};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use utoipa::ToSchema;

use super::text::text_or_number;
use super::{
    Condition, EditorMessage, Outcome, PatternContent, Step, StudyPattern, Text, ValidationError,
};

/// A CP in the service's model (`POST /v1/cps`).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PatternInput {
    #[serde(default)]
    #[schema(maximum = 2147483647)]
    pub cp_num: Option<u32>,
    pub name: Text,
    #[serde(default, deserialize_with = "text_or_number")]
    pub participant: Option<Text>,
    #[serde(default)]
    #[schema(minimum = 1, maximum = 2147483647)]
    pub round: Option<u32>,
    #[serde(default)]
    pub event_time: Option<DateTime<Utc>>,
    #[schema(min_items = 1)]
    pub situation: Vec<Condition>,
    #[serde(default)]
    pub end_conditions: Vec<Condition>,
    pub steps: Vec<Step>,
    #[serde(default)]
    pub outcome: Option<Outcome>,
}

impl TryFrom<PatternInput> for PatternContent {
    type Error = ValidationError;

    fn try_from(input: PatternInput) -> Result<Self, Self::Error> {
        PatternContent {
            cp_num: input.cp_num,
            name: input.name,
            participant: input.participant,
            round: input.round,
            event_time: input.event_time,
            situation_flat: Condition::flatten(&input.situation),
            situation: input.situation,
            end_conditions: input.end_conditions,
            steps: input.steps,
            outcome: input.outcome,
        }
        .validated()
    }
}

/// `PATCH /v1/cps/{id}`: the fields present replace the stored ones; `null` clears
/// an optional field. Status has its own endpoints.
#[derive(Debug, Clone, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PatternPatch {
    #[serde(default, deserialize_with = "not_null")]
    #[schema(value_type = Text, required = false)]
    pub name: Option<Text>,
    #[serde(default, deserialize_with = "present_text_or_number")]
    pub participant: Option<Option<Text>>,
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Option<u32>, minimum = 1, maximum = 2147483647)]
    pub round: Option<Option<u32>>,
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Option<DateTime<Utc>>)]
    pub event_time: Option<Option<DateTime<Utc>>>,
    #[serde(default, deserialize_with = "not_null")]
    #[schema(value_type = Vec<Condition>, required = false, min_items = 1)]
    pub situation: Option<Vec<Condition>>,
    #[serde(default, deserialize_with = "not_null")]
    #[schema(value_type = Vec<Condition>, required = false)]
    pub end_conditions: Option<Vec<Condition>>,
    #[serde(default, deserialize_with = "not_null")]
    #[schema(value_type = Vec<Step>, required = false)]
    pub steps: Option<Vec<Step>>,
    #[serde(default, deserialize_with = "present")]
    #[schema(value_type = Option<Outcome>)]
    pub outcome: Option<Option<Outcome>>,
}

/// Tells a field that is present with `null` (`Some(None)`) from an absent one (`None`).
fn present<'de, D, T>(deserializer: D) -> Result<Option<Option<T>>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<T>::deserialize(deserializer).map(Some)
}

/// For fields a CP cannot be without: `null` is refused rather than read as "keep".
fn not_null<'de, D, T>(deserializer: D) -> Result<Option<T>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    use serde::de::Error;
    Option::<T>::deserialize(deserializer)?
        .map(Some)
        .ok_or_else(|| D::Error::custom("may not be null; leave the field out to keep it"))
}

fn present_text_or_number<'de, D>(deserializer: D) -> Result<Option<Option<Text>>, D::Error>
where
    D: serde::Deserializer<'de>,
{
    text_or_number(deserializer).map(Some)
}

impl PatternPatch {
    pub fn is_empty(&self) -> bool {
        self.name.is_none()
            && self.participant.is_none()
            && self.round.is_none()
            && self.event_time.is_none()
            && self.situation.is_none()
            && self.end_conditions.is_none()
            && self.steps.is_none()
            && self.outcome.is_none()
    }

    /// The content after this patch, validated as a whole.
    pub fn apply(self, mut content: PatternContent) -> Result<PatternContent, ValidationError> {
        if let Some(name) = self.name {
            content.name = name;
        }
        if let Some(participant) = self.participant {
            content.participant = participant;
        }
        if let Some(round) = self.round {
            content.round = round;
        }
        if let Some(event_time) = self.event_time {
            content.event_time = event_time;
        }
        if let Some(situation) = self.situation {
            content.situation = situation;
            content.reflatten();
        }
        if let Some(end_conditions) = self.end_conditions {
            content.end_conditions = end_conditions;
        }
        if let Some(steps) = self.steps {
            content.steps = steps;
        }
        if let Some(outcome) = self.outcome {
            content.outcome = outcome;
        }
        content.validated()
    }
}

/// Deserializes `T`, reporting the JSON path of the first offending field.
pub fn from_json_value<T: DeserializeOwned>(
    value: serde_json::Value,
) -> Result<T, ValidationError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        field_error(&path, e.into_inner().to_string())
    })
}

/// A deserialisation error at a JSON path as a [`ValidationError`]. serde reports a
/// missing field at its parent's path, and serde_json appends "at line 1 column 9";
/// the field says where instead.
pub fn field_error(path: &str, reason: String) -> ValidationError {
    let named = reason
        .strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next());
    let field = match (path, named) {
        (".", Some(name)) => name.to_owned(),
        (".", None) => String::new(),
        (parent, Some(name)) => format!("{parent}.{name}"),
        (parent, None) => parent.to_owned(),
    };
    let reason = reason
        .rsplit_once(" at line ")
        .map_or(reason.as_str(), |(r, _)| r)
        .to_owned();
    ValidationError::new(field, reason)
}

/// A CP in the service's model, the study's box format, or the MATRX editor's message,
/// sent as it is (told apart by each format's own keys).
#[derive(Debug, ToSchema)]
#[serde(untagged)]
pub enum PatternInputShape {
    Model(PatternInput),
    Study(StudyPattern),
    Editor(EditorMessage),
}

impl PatternInputShape {
    /// The MATRX editor's message is recognised by its own keys (`actionA`, `actionB`,
    /// `postsitu`), the study's box format by its own (`cp_name`, `HumanAction`,
    /// `RobotAction`). Keys, not serde's untagged trial and error, so that an error names
    /// the field of the shape the client meant.
    pub fn from_json(value: serde_json::Value) -> Result<Self, ValidationError> {
        let Some(object) = value.as_object() else {
            return Err(ValidationError::new("", "a CP must be a JSON object"));
        };
        let has_any = |keys: &[&str]| keys.iter().any(|key| object.contains_key(*key));
        Ok(if has_any(&["actionA", "actionB", "postsitu"]) {
            Self::Editor(from_json_value(value)?)
        } else if has_any(&["cp_name", "HumanAction", "RobotAction"]) {
            Self::Study(from_json_value(value)?)
        } else {
            Self::Model(from_json_value(value)?)
        })
    }

    pub fn into_content(self) -> Result<PatternContent, ValidationError> {
        match self {
            Self::Model(input) => input.try_into(),
            Self::Study(study) => study.into_content(),
            Self::Editor(message) => message.into_content(),
        }
    }
}

/// Reads a CP in any accepted shape ([`PatternInputShape`]).
pub fn parse_pattern_json(value: serde_json::Value) -> Result<PatternContent, ValidationError> {
    PatternInputShape::from_json(value)?.into_content()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn valid() -> serde_json::Value {
        json!({
            "name": "Rock at the top",
            "participant": 4081,
            "round": 2,
            "situation": [{"object": "Large rock", "location": "Top of rock pile"}],
            "steps": [{"robot": {"action": "Pick up <object> in <location>", "object": "Large rock"}}],
            "outcome": {"time_elapsed": 2553, "remaining_rocks": 10, "victim_harm": 300, "success": false}
        })
    }

    #[test]
    fn model_shape_is_accepted() {
        let content = parse_pattern_json(valid()).unwrap();
        assert_eq!(content.participant.unwrap().as_str(), "4081");
        assert_eq!(
            content.situation_flat.object.unwrap().as_str(),
            "Large rock"
        );
        assert_eq!(content.steps.len(), 1);
    }

    #[test]
    fn errors_name_the_field() {
        let cases: Vec<(serde_json::Value, &str)> = vec![
            (json!({"name": 5}), "name"),
            (
                json!({"name": "x", "situation": [{"colour": "red"}], "steps": []}),
                "situation[0].colour",
            ),
            (json!({"name": "  ", "situation": [], "steps": []}), "name"),
            (
                json!({"name": "x", "situation": [{"object": ""}], "steps": []}),
                "situation[0].object",
            ),
            (
                json!({"name": "x", "situation": [{"object": "a"}], "steps": [{"robot": {"action": 1}}]}),
                "steps[0].robot.action",
            ),
            (
                json!({"name": "x", "situation": [{"object": "a"}]}),
                "steps",
            ),
            (
                json!({"name": "x", "bogus": 1, "situation": [{"object": "a"}], "steps": []}),
                "bogus",
            ),
            (json!([1]), ""),
        ];
        for (value, field) in cases {
            let err = parse_pattern_json(value.clone()).unwrap_err();
            assert_eq!(err.field, field, "{value} -> {err}");
        }
        let mut negative = valid();
        negative["outcome"]["victim_harm"] = json!(-1);
        assert_eq!(
            parse_pattern_json(negative).unwrap_err().field,
            "outcome.victim_harm"
        );
    }

    #[test]
    fn patch_keeps_absent_fields_and_clears_nulls() {
        let content = parse_pattern_json(valid()).unwrap();
        let patch: PatternPatch =
            from_json_value(json!({"participant": null, "name": "New"})).unwrap();
        let patched = patch.apply(content.clone()).unwrap();
        assert_eq!(patched.name.as_str(), "New");
        assert_eq!(patched.participant, None);
        assert_eq!(patched.round, content.round);
        assert_eq!(patched.outcome, content.outcome);
    }
}
