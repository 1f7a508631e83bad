//! How a robot names a CP: by id, by the source's `cp_num`, or by its name.

use std::fmt;

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use super::MAX_TEXT_CHARS;

/// `"7f0c…"` (an id), `90` (a cp_num) or `"Rock to the right"` (a name, looked up in
/// the episode's memory). The study's robot knew its CPs by name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(untagged)]
pub enum CpRef {
    Id(Uuid),
    Num(u32),
    Name(String),
}

// By hand: untagged deserialisation would take a UUID-shaped name for a name and
// gives an unhelpful error for a wrong type.
impl<'de> Deserialize<'de> for CpRef {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct AnyRef;
        impl Visitor<'_> for AnyRef {
            type Value = CpRef;

            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a CP id, cp_num or name")
            }

            fn visit_u64<E: de::Error>(self, n: u64) -> Result<CpRef, E> {
                u32::try_from(n)
                    .ok()
                    .filter(|n| i32::try_from(*n).is_ok())
                    .map(CpRef::Num)
                    .ok_or_else(|| E::custom("a cp_num is at most 2147483647"))
            }

            fn visit_i64<E: de::Error>(self, n: i64) -> Result<CpRef, E> {
                u64::try_from(n)
                    .map_err(|_| E::custom("a cp_num is not negative"))
                    .and_then(|n| self.visit_u64(n))
            }

            fn visit_str<E: de::Error>(self, raw: &str) -> Result<CpRef, E> {
                if let Ok(id) = Uuid::parse_str(raw) {
                    return Ok(CpRef::Id(id));
                }
                let name = raw.trim();
                if name.is_empty() {
                    return Err(E::custom("a CP name must not be empty"));
                }
                if name.chars().count() > MAX_TEXT_CHARS {
                    return Err(E::custom(format!(
                        "a CP name is at most {MAX_TEXT_CHARS} characters"
                    )));
                }
                Ok(CpRef::Name(name.to_owned()))
            }
        }
        deserializer.deserialize_any(AnyRef)
    }
}

impl fmt::Display for CpRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CpRef::Id(id) => write!(f, "{id}"),
            CpRef::Num(n) => write!(f, "cp_num {n}"),
            CpRef::Name(name) => write!(f, "`{name}`"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_numbers_and_names() {
        let id = Uuid::new_v4();
        let read = |v: serde_json::Value| serde_json::from_value::<CpRef>(v);
        assert_eq!(
            read(serde_json::json!(id.to_string())).unwrap(),
            CpRef::Id(id)
        );
        assert_eq!(read(serde_json::json!(90)).unwrap(), CpRef::Num(90));
        assert_eq!(
            read(serde_json::json!(" Rock right ")).unwrap(),
            CpRef::Name("Rock right".to_owned())
        );
        assert!(read(serde_json::json!(-1)).is_err());
        assert!(read(serde_json::json!(4_294_967_295u64)).is_err());
        assert!(read(serde_json::json!("  ")).is_err());
        assert!(read(serde_json::json!(1.5)).is_err());
        assert!(read(serde_json::json!(null)).is_err());
    }
}
