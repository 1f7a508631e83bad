//! Free strings of the MATRX vocabulary (`Large rock`, `<Left> side of field`).

use serde::{Deserialize, Deserializer, Serialize};

use super::ValidationError;

/// Longest accepted string, in characters, after trimming.
pub const MAX_TEXT_CHARS: usize = 200;

/// A string of at most 200 characters with something besides spaces in it, trimmed.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(transparent)]
pub struct Text(String);

/// Deserializing validates, so a bad string anywhere in a CP is reported with its
/// JSON path (through `serde_path_to_error`).
impl<'de> Deserialize<'de> for Text {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let raw = String::deserialize(deserializer)?;
        Text::parse(&raw, "").map_err(|e| serde::de::Error::custom(e.reason))
    }
}

/// Identifiers such as a participant number arrive as JSON numbers from the study
/// files and as strings from other clients; both become text.
pub fn text_or_number<'de, D: Deserializer<'de>>(
    deserializer: D,
) -> Result<Option<Text>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        Text(String),
        Number(u64),
    }
    match Option::<Raw>::deserialize(deserializer)? {
        None => Ok(None),
        Some(Raw::Number(n)) => Ok(Some(Text(n.to_string()))),
        Some(Raw::Text(s)) => Text::parse(&s, "")
            .map(Some)
            .map_err(|e| serde::de::Error::custom(e.reason)),
    }
}

impl Text {
    pub fn parse(raw: &str, field: impl Into<String>) -> Result<Self, ValidationError> {
        let trimmed = raw.trim();
        if trimmed.is_empty() {
            return Err(ValidationError::new(field, "must not be empty"));
        }
        // Counted as sent, spaces included, as the spec's maxLength counts.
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
        Ok(Self(trimmed.to_owned()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The form used for comparisons (see [`normalize`]).
    pub fn normalized(&self) -> String {
        normalize(&self.0)
    }
}

/// What [`Text::parse`] accepts, as an ECMA-262 pattern for the OpenAPI document: no
/// control character (`char::is_control`, Unicode Cc) and at least one character that
/// trimming keeps (Rust's `White_Space`, less the controls already excluded).
pub const TEXT_PATTERN: &str = "^[^\\u0000-\\u001F\\u007F-\\u009F]*\
    [^\\u0000-\\u0020\\u007F-\\u00A0\\u1680\\u2000-\\u200A\\u2028\\u2029\\u202F\\u205F\\u3000]\
    [^\\u0000-\\u001F\\u007F-\\u009F]*$";

/// One schema for every text field, so the spec states the rules [`Text::parse`] applies.
impl utoipa::PartialSchema for Text {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::ObjectBuilder::new()
            .schema_type(utoipa::openapi::schema::Type::String)
            .min_length(Some(1))
            .max_length(Some(MAX_TEXT_CHARS))
            .pattern(Some(TEXT_PATTERN))
            .description(Some(
                "Free text: 1 to 200 characters, not all of them spaces, and no control characters; \
                 leading and trailing spaces are dropped.",
            ))
            .into()
    }
}

impl utoipa::ToSchema for Text {}

/// What a tick's fact terms (object, actor, location) must be: [`TEXT_PATTERN`], with `<`
/// and `>` also not counting as content, since [`normalize`] drops them.
pub const TERM_PATTERN: &str = "^[^\\u0000-\\u001F\\u007F-\\u009F]*\
    [^<>\\u0000-\\u0020\\u007F-\\u00A0\\u1680\\u2000-\\u200A\\u2028\\u2029\\u202F\\u205F\\u3000]\
    [^\\u0000-\\u001F\\u007F-\\u009F]*$";

/// The schema of a fact's term: text that still says something once normalised.
pub struct Term;

impl utoipa::PartialSchema for Term {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
        utoipa::openapi::ObjectBuilder::new()
            .schema_type(utoipa::openapi::schema::Type::String)
            .min_length(Some(1))
            .max_length(Some(MAX_TEXT_CHARS))
            .pattern(Some(TERM_PATTERN))
            .description(Some(
                "A term as the robot observes it: 1 to 200 characters with something besides \
                 spaces, `<` and `>`, and no control characters; compared normalised.",
            ))
            .into()
    }
}

impl utoipa::ToSchema for Term {}

impl AsRef<str> for Text {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Display for Text {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// Comparison form of a MATRX string: `<` and `>` removed, whitespace collapsed,
/// case folded. `<Left> side of field` equals `left  side of FIELD`; this is what the
/// MATRX agent computes before comparing, since the editor already resolved the choice.
pub fn normalize(raw: &str) -> String {
    let mut out = String::with_capacity(raw.len());
    for word in raw.split(['<', '>']).collect::<String>().split_whitespace() {
        if !out.is_empty() {
            out.push(' ');
        }
        out.extend(word.chars().flat_map(char::to_lowercase));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_trimmed_and_bounded() {
        assert_eq!(
            Text::parse("  Large rock ", "f").unwrap().as_str(),
            "Large rock"
        );
        assert_eq!(
            Text::parse("   ", "f").unwrap_err().reason,
            "must not be empty"
        );
        assert!(Text::parse(&"x".repeat(200), "f").is_ok());
        assert!(Text::parse(&"x".repeat(201), "f").is_err());
        assert!(Text::parse(&format!(" {}", "x".repeat(200)), "f").is_err());
        assert!(Text::parse("a\u{0}b", "f").is_err());
        // Characters, not bytes, are counted.
        assert!(Text::parse(&"é".repeat(200), "f").is_ok());
    }

    #[test]
    fn normalization_matches_the_matrx_agent() {
        let cases = [
            ("<Left> side of field", "left side of field"),
            ("Left side of field", "left side of field"),
            ("  TOP   of\trock pile ", "top of rock pile"),
            ("On top of <Object>", "on top of object"),
            ("", ""),
        ];
        for (raw, want) in cases {
            assert_eq!(normalize(raw), want, "{raw:?}");
        }
    }

    /// The spec's pattern (checked by clients and the contract fuzzer) and the parser
    /// agree on what is text.
    #[test]
    fn the_documented_pattern_accepts_what_parse_accepts() {
        let pattern = regex::Regex::new(TEXT_PATTERN).expect("TEXT_PATTERN compiles");
        let samples = [
            "Large rock",
            " a ",
            "a",
            " ",
            "",
            "\t",
            "a\u{0}b",
            "a\u{7f}",
            "a\u{85}",
            "\u{a0}",
            "\u{3000}",
            "x\u{3000}",
            "\u{2028}",
            "\u{feff}",
            "é",
            "🙂",
            "\u{200b}",
            "a\nb",
            "<Left> side of field",
            "\u{1680}\u{2000}\u{205f}",
            "\u{9f}a",
        ];
        for sample in samples {
            assert_eq!(
                pattern.is_match(sample),
                Text::parse(sample, "f").is_ok(),
                "{sample:?}"
            );
        }
    }
}
