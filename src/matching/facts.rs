//! What a robot observes on a tick: facts, each a map of `object`, `location` (one
//! name or a list of names the thing is in) and `actor`, validated and normalised.

use std::fmt;

use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use utoipa::ToSchema;

use crate::domain::{MAX_TEXT_CHARS, Term, ValidationError, normalize};

/// Bound on facts per tick; a MATRX world has a few dozen objects.
pub const MAX_FACTS: usize = 512;
/// Bound on the names of one list location.
pub const MAX_LOCATIONS: usize = 32;

/// A location as the agent sends it: one name, or every area the thing is in.
#[derive(Debug, Clone)]
pub enum LocationInput {
    One(String),
    Many(Vec<String>),
}

/// By hand: a derived schema cannot bound the list or name its items' rules.
impl utoipa::PartialSchema for LocationInput {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        use utoipa::openapi::schema::{ArrayBuilder, OneOfBuilder};
        let names = ArrayBuilder::new()
            .items(Term::schema())
            .max_items(Some(MAX_LOCATIONS));
        OneOfBuilder::new().item(Term::schema()).item(names).into()
    }
}

impl ToSchema for LocationInput {}

// By hand rather than `#[serde(untagged)]`: untagged buffers every location and builds an
// error for each variant that does not fit, a cost paid on every fact of every tick.
impl<'de> Deserialize<'de> for LocationInput {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct NameOrNames;
        impl<'de> Visitor<'de> for NameOrNames {
            type Value = LocationInput;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a location name or a list of names")
            }

            fn visit_str<E: de::Error>(self, name: &str) -> Result<LocationInput, E> {
                Ok(LocationInput::One(name.to_owned()))
            }

            fn visit_string<E: de::Error>(self, name: String) -> Result<LocationInput, E> {
                Ok(LocationInput::One(name))
            }

            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<LocationInput, A::Error> {
                let mut names = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(MAX_LOCATIONS));
                while let Some(name) = seq.next_element()? {
                    names.push(name);
                }
                Ok(LocationInput::Many(names))
            }
        }
        deserializer.deserialize_any(NameOrNames)
    }
}

/// One observed thing, e.g. `{"object": "Large rock", "location": ["Top of rock pile", "Rock pile"]}`.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(min_properties = 1)]
pub struct FactInput {
    #[serde(default, deserialize_with = "not_null")]
    #[schema(value_type = Term, required = false, example = "Large rock")]
    pub object: Option<String>,
    #[serde(default, deserialize_with = "not_null")]
    #[schema(value_type = LocationInput, required = false)]
    pub location: Option<LocationInput>,
    #[serde(default, deserialize_with = "not_null")]
    #[schema(value_type = Term, required = false, example = "Human")]
    pub actor: Option<String>,
}

/// A fact's key, when present, holds a term: `null` is refused as the schema says, not
/// read as absent.
fn not_null<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    deserializer: D,
) -> Result<Option<T>, D::Error> {
    Option::<T>::deserialize(deserializer)?
        .map(Some)
        .ok_or_else(|| de::Error::custom("may not be null; leave the key out"))
}

/// A fact in comparison form ([`normalize`]d strings).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NormFact {
    pub object: Option<String>,
    /// `None`: the fact carries no location; `Some`: the names it is in (may be empty).
    pub locations: Option<Vec<String>>,
    pub actor: Option<String>,
}

fn checked(raw: &str, field: String) -> Result<String, ValidationError> {
    // Counted as sent, as `Text::parse` does and `TERM_PATTERN` documents.
    let chars = raw.chars().count();
    if chars > MAX_TEXT_CHARS {
        return Err(ValidationError::new(
            field,
            format!("must be at most {MAX_TEXT_CHARS} characters (got {chars})"),
        ));
    }
    if raw.chars().any(char::is_control) {
        return Err(ValidationError::new(
            field,
            "must not contain control characters",
        ));
    }
    let norm = normalize(raw);
    if norm.is_empty() {
        return Err(ValidationError::new(field, "must not be empty"));
    }
    Ok(norm)
}

/// Validates and normalises the facts of one tick; errors name `facts[i].key`.
pub fn normalize_facts(facts: &[FactInput]) -> Result<Vec<NormFact>, ValidationError> {
    if facts.len() > MAX_FACTS {
        return Err(ValidationError::new(
            "facts",
            format!("at most {MAX_FACTS} facts per tick (got {})", facts.len()),
        ));
    }
    facts
        .iter()
        .enumerate()
        .map(|(i, fact)| {
            let object = fact
                .object
                .as_deref()
                .map(|o| checked(o, format!("facts[{i}].object")))
                .transpose()?;
            let actor = fact
                .actor
                .as_deref()
                .map(|a| checked(a, format!("facts[{i}].actor")))
                .transpose()?;
            let locations = match &fact.location {
                None => None,
                Some(LocationInput::One(name)) => {
                    Some(vec![checked(name, format!("facts[{i}].location"))?])
                }
                Some(LocationInput::Many(names)) => {
                    if names.len() > MAX_LOCATIONS {
                        return Err(ValidationError::new(
                            format!("facts[{i}].location"),
                            format!("at most {MAX_LOCATIONS} names (got {})", names.len()),
                        ));
                    }
                    Some(
                        names
                            .iter()
                            .enumerate()
                            .map(|(j, n)| checked(n, format!("facts[{i}].location[{j}]")))
                            .collect::<Result<Vec<_>, _>>()?,
                    )
                }
            };
            if object.is_none() && locations.is_none() && actor.is_none() {
                return Err(ValidationError::new(
                    format!("facts[{i}]"),
                    "a fact needs at least one of object, location, actor",
                ));
            }
            Ok(NormFact {
                object,
                locations,
                actor,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_term_pattern_accepts_what_the_tick_accepts() {
        let pattern = regex::Regex::new(crate::domain::TERM_PATTERN).unwrap();
        let long = "r".repeat(MAX_TEXT_CHARS + 1);
        for term in [
            "Large rock",
            " Top of rock pile ",
            "<Left> side",
            "<>",
            "< >",
            " ",
            "",
            "a\tb",
            "\u{85}x",
            "x\u{3000}",
            "\u{3000}",
            &long,
            "\u{e9}",
        ] {
            let documented = pattern.is_match(term) && term.chars().count() <= MAX_TEXT_CHARS;
            let accepted = checked(term, "object".into()).is_ok();
            assert_eq!(documented, accepted, "{term:?}");
        }
    }

    fn parse(json: serde_json::Value) -> Result<Vec<NormFact>, ValidationError> {
        let facts: Vec<FactInput> = serde_json::from_value(json)
            .map_err(|e| ValidationError::new("facts", e.to_string()))?;
        normalize_facts(&facts)
    }

    #[test]
    fn facts_are_normalised_and_list_locations_kept() {
        let facts = parse(serde_json::json!([
            {"object": " LARGE  rock", "location": ["<Left> side of field", "Field"]},
            {"actor": "Human", "location": "Top of rock pile"}
        ]))
        .unwrap();
        assert_eq!(facts[0].object.as_deref(), Some("large rock"));
        assert_eq!(
            facts[0].locations,
            Some(vec!["left side of field".to_owned(), "field".to_owned()])
        );
        assert_eq!(facts[1].actor.as_deref(), Some("human"));
    }

    #[test]
    fn malformed_facts_name_the_field() {
        assert_eq!(
            parse(serde_json::json!([{}])).unwrap_err().field,
            "facts[0]"
        );
        assert_eq!(
            parse(serde_json::json!([{"object": "a"}, {"object": "  "}]))
                .unwrap_err()
                .field,
            "facts[1].object"
        );
        assert_eq!(
            parse(serde_json::json!([{"location": ["a", "<>"]}]))
                .unwrap_err()
                .field,
            "facts[0].location[1]"
        );
        assert!(parse(serde_json::json!([{"colour": "red"}])).is_err());
        assert!(parse(serde_json::json!([{"location": 3}])).is_err());
        assert!(parse(serde_json::json!([{"location": ["a", 3]}])).is_err());
    }
}
