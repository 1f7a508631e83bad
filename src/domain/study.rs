//! The study's CP format (`raw-data.json`), which is also what the MATRX CP editor
//! produces: situation boxes of typed items and per-step action slots.

use chrono::{DateTime, NaiveDateTime, Utc};
use serde::Deserialize;
use utoipa::ToSchema;

use super::text::text_or_number;
use super::{Action, Condition, Outcome, PatternContent, Step, Text, ValidationError, normalize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum StudyItemKind {
    Object,
    Location,
    Actor,
    Action,
}

#[derive(Debug, Clone, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StudyItem {
    #[serde(rename = "type")]
    pub kind: StudyItemKind,
    pub content: Text,
}

/// One CP as the study stored it. `remaining_time` is misnamed in the source: it is
/// the time *elapsed* in the round.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct StudyPattern {
    #[serde(default)]
    #[schema(maximum = 2147483647)]
    pub cp_num: Option<u32>,
    #[serde(default, deserialize_with = "text_or_number")]
    pub participant: Option<Text>,
    pub cp_name: Text,
    #[serde(default)]
    pub ticks_lasted: Option<u32>,
    #[serde(default)]
    #[schema(minimum = 1, maximum = 2147483647)]
    pub round_num: Option<u32>,
    /// Local wall-clock time without zone, as the study wrote it.
    #[serde(default)]
    pub timestamp: Option<String>,
    #[serde(default)]
    pub unix_timestamp: Option<i64>,
    #[serde(default)]
    pub remaining_time: Option<u32>,
    #[serde(default)]
    pub remaining_rocks: Option<u32>,
    #[serde(default)]
    pub victim_harm: Option<u32>,
    pub situation: Vec<Vec<StudyItem>>,
    #[serde(default)]
    pub HumanAction: Vec<Vec<StudyItem>>,
    #[serde(default)]
    pub RobotAction: Vec<Vec<StudyItem>>,
    /// The end situation (the editor's `postsitu`): boxes as in `situation`; when they
    /// all hold the robot stops the CP. The study's export has none.
    #[serde(default)]
    pub end_situation: Vec<Vec<StudyItem>>,
}

impl StudyPattern {
    pub fn into_content(self) -> Result<PatternContent, ValidationError> {
        if self.HumanAction.len() != self.RobotAction.len()
            && !self.HumanAction.is_empty()
            && !self.RobotAction.is_empty()
        {
            return Err(ValidationError::new(
                "HumanAction",
                format!(
                    "HumanAction and RobotAction must have one slot per step ({} vs {})",
                    self.HumanAction.len(),
                    self.RobotAction.len()
                ),
            ));
        }
        let event_time = self.event_time()?;
        let situation_flat = flatten_items(self.situation.iter().flatten());
        let situation = boxes_to_conditions(&self.situation);
        let end_conditions = boxes_to_conditions(&self.end_situation);
        let slots = self.HumanAction.len().max(self.RobotAction.len());
        let slot = |slots: &[Vec<StudyItem>], k: usize| {
            slots.get(k).and_then(|items| action_from_items(items))
        };
        let steps = (0..slots)
            .map(|k| Step {
                human: slot(&self.HumanAction, k),
                robot: slot(&self.RobotAction, k),
            })
            .collect();
        let outcome = match (self.remaining_time, self.remaining_rocks, self.victim_harm) {
            (Some(time_elapsed), Some(remaining_rocks), Some(victim_harm)) => Some(Outcome {
                time_elapsed,
                ticks_lasted: self.ticks_lasted.unwrap_or(0),
                remaining_rocks,
                victim_harm,
                success: remaining_rocks == 0,
            }),
            _ => None,
        };
        PatternContent {
            cp_num: self.cp_num,
            name: self.cp_name,
            participant: self.participant,
            round: self.round_num,
            event_time,
            situation,
            situation_flat,
            end_conditions,
            steps,
            outcome,
        }
        .validated()
        .map_err(|mut e| {
            // Name the field as the study's file spells it, not as the model does.
            let study_name = match e.field.as_str() {
                "round" => Some("round_num"),
                "name" => Some("cp_name"),
                _ => None,
            };
            if let Some(name) = study_name {
                e.field = name.to_owned();
            }
            e
        })
    }

    fn event_time(&self) -> Result<Option<DateTime<Utc>>, ValidationError> {
        if let Some(seconds) = self.unix_timestamp {
            return DateTime::from_timestamp(seconds, 0)
                .map(Some)
                .ok_or_else(|| ValidationError::new("unix_timestamp", "out of range"));
        }
        match &self.timestamp {
            None => Ok(None),
            Some(raw) => NaiveDateTime::parse_from_str(raw, "%Y-%m-%dT%H:%M:%S")
                .map(|t| Some(t.and_utc()))
                .map_err(|_| ValidationError::new("timestamp", "expected YYYY-MM-DDTHH:MM:SS")),
        }
    }
}

/// Turns situation boxes into conditions (ARCHITECTURE.md, "Boxes"):
/// - a location with an `<Object>`/`<Actor>` placeholder is filled by the box's last
///   object/actor item, which is then no subject itself;
/// - every remaining object and every remaining actor is a subject: one condition per
///   subject, at the box's location (`Large rock, Robot, Top of rock pile` is the rock
///   there and the robot there);
/// - a box without subjects is one condition of its location; an empty box is none.
pub fn boxes_to_conditions(boxes: &[Vec<StudyItem>]) -> Vec<Condition> {
    let mut conditions = Vec::new();
    for items in boxes {
        let of_kind = |kind| -> Vec<&Text> {
            items
                .iter()
                .filter(|i| i.kind == kind)
                .map(|i| &i.content)
                .collect()
        };
        let mut objects = of_kind(StudyItemKind::Object);
        let mut actors = of_kind(StudyItemKind::Actor);
        let location = of_kind(StudyItemKind::Location).last().copied();
        let location = location.map(|loc| {
            let placeholder = normalize(loc.as_str());
            if placeholder.ends_with(" object") && loc.as_str().contains("<Object>") {
                fill(loc, "<Object>", objects.pop())
            } else if placeholder.ends_with(" actor") && loc.as_str().contains("<Actor>") {
                fill(loc, "<Actor>", actors.pop())
            } else {
                loc.clone()
            }
        });
        let subjects = objects
            .into_iter()
            .map(|object| Condition {
                object: Some(object.clone()),
                location: location.clone(),
                actor: None,
            })
            .chain(actors.into_iter().map(|actor| Condition {
                object: None,
                location: location.clone(),
                actor: Some(actor.clone()),
            }));
        let before = conditions.len();
        for condition in subjects {
            if !conditions[before..].contains(&condition) {
                conditions.push(condition);
            }
        }
        if conditions.len() == before && location.is_some() {
            conditions.push(Condition {
                object: None,
                location,
                actor: None,
            });
        }
    }
    conditions
}

/// `On top of <Object>` + `Large rock` → `On top of Large rock`; with nothing to fill
/// it with the placeholder stays, so the condition still shows what was meant.
fn fill(location: &Text, placeholder: &str, with: Option<&Text>) -> Text {
    match with {
        Some(value) => {
            let filled = location.as_str().replace(placeholder, value.as_str());
            Text::parse(&filled, "situation").unwrap_or_else(|_| location.clone())
        }
        None => location.clone(),
    }
}

/// The paper's flattening: every item overwrites the key of its kind.
fn flatten_items<'a>(items: impl Iterator<Item = &'a StudyItem>) -> Condition {
    let mut flat = Condition::default();
    for item in items {
        let value = Some(item.content.clone());
        match item.kind {
            StudyItemKind::Object => flat.object = value,
            StudyItemKind::Location => flat.location = value,
            StudyItemKind::Actor => flat.actor = value,
            StudyItemKind::Action => {}
        }
    }
    flat
}

/// An action slot, flattened the paper's way (later items win); `None` when empty.
fn action_from_items(items: &[StudyItem]) -> Option<Action> {
    let mut action = Action::default();
    for item in items {
        let value = Some(item.content.clone());
        match item.kind {
            StudyItemKind::Action => action.action = value,
            StudyItemKind::Object => action.object = value,
            StudyItemKind::Location => action.location = value,
            StudyItemKind::Actor => action.actor = value,
        }
    }
    (!action.is_empty()).then_some(action)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn item(kind: StudyItemKind, content: &str) -> StudyItem {
        StudyItem {
            kind,
            content: Text::parse(content, "c").unwrap(),
        }
    }
    use StudyItemKind::{Actor, Location, Object};

    fn cond(object: Option<&str>, location: Option<&str>, actor: Option<&str>) -> Condition {
        let t = |s: Option<&str>| s.map(|s| Text::parse(s, "t").unwrap());
        Condition {
            object: t(object),
            location: t(location),
            actor: t(actor),
        }
    }

    #[test]
    fn a_bad_round_or_name_is_reported_by_the_study_files_field_name() {
        let study = |round: u64| -> StudyPattern {
            serde_json::from_value(serde_json::json!({
                "cp_name": "Pick up rock", "round_num": round,
                "situation": [[{"type": "object", "content": "Large rock"}]],
                "HumanAction": [[{"type": "action", "content": "Pick up <object>"}, {"type": "object", "content": "Large rock"}]],
                "RobotAction": [],
            }))
            .unwrap()
        };
        assert_eq!(study(0).into_content().unwrap_err().field, "round_num");
        let past_range = u64::from(crate::domain::MAX_INTEGER) + 1;
        assert_eq!(
            study(past_range).into_content().unwrap_err().field,
            "round_num"
        );
        assert!(study(3).into_content().is_ok());
    }

    #[test]
    fn box_rules() {
        let cases: Vec<(Vec<StudyItem>, Vec<Condition>)> = vec![
            // placeholder filled by the last object, which is then no subject
            (
                vec![
                    item(Object, "Small rock"),
                    item(Location, "On top of <Object>"),
                    item(Object, "Large rock"),
                ],
                vec![cond(Some("Small rock"), Some("On top of Large rock"), None)],
            ),
            // actor placeholder
            (
                vec![
                    item(Object, "Large rock"),
                    item(Location, "On top of <Actor>"),
                    item(Actor, "Victim"),
                ],
                vec![cond(Some("Large rock"), Some("On top of Victim"), None)],
            ),
            // one condition per subject object
            (
                vec![
                    item(Object, "Brown rock"),
                    item(Object, "Small rock"),
                    item(Location, "Top of rock pile"),
                ],
                vec![
                    cond(Some("Brown rock"), Some("Top of rock pile"), None),
                    cond(Some("Small rock"), Some("Top of rock pile"), None),
                ],
            ),
            // an actor alone is the subject
            (
                vec![item(Actor, "Human"), item(Location, "<Left> side of field")],
                vec![cond(None, Some("<Left> side of field"), Some("Human"))],
            ),
            // an object and an actor are two subjects at the box's location (CPs 113-117)
            (
                vec![
                    item(Object, "Large rock"),
                    item(Actor, "Robot"),
                    item(Location, "Top of rock pile"),
                ],
                vec![
                    cond(Some("Large rock"), Some("Top of rock pile"), None),
                    cond(None, Some("Top of rock pile"), Some("Robot")),
                ],
            ),
            // every actor is a subject
            (
                vec![
                    item(Actor, "Robot"),
                    item(Actor, "Human"),
                    item(Location, "Bottom of rock pile"),
                ],
                vec![
                    cond(None, Some("Bottom of rock pile"), Some("Robot")),
                    cond(None, Some("Bottom of rock pile"), Some("Human")),
                ],
            ),
            // a location alone is one condition of that location
            (
                vec![item(Location, "Top of rock pile")],
                vec![cond(None, Some("Top of rock pile"), None)],
            ),
            // placeholder with nothing to fill it
            (
                vec![item(Location, "On top of <Object>")],
                vec![cond(None, Some("On top of <Object>"), None)],
            ),
            (vec![], vec![]),
        ];
        for (items, want) in cases {
            assert_eq!(
                boxes_to_conditions(std::slice::from_ref(&items)),
                want,
                "{items:?}"
            );
        }
    }

    #[test]
    fn actions_flatten_with_later_items_winning() {
        let items = vec![
            item(StudyItemKind::Action, "Pick up <object> in <location>"),
            item(Object, "Brown rock"),
            item(Location, "On top of <Object>"),
            item(Object, "Large rock"),
        ];
        let action = action_from_items(&items).unwrap();
        assert_eq!(action.object.unwrap().as_str(), "Large rock");
        assert_eq!(action.location.unwrap().as_str(), "On top of <Object>");
        assert!(action_from_items(&[]).is_none());
    }
}
