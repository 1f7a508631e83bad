//! The text a situation or action node is embedded from (ARCHITECTURE.md, "Learning").

/// `"Action: {a}. Actor: {b}. Location: {c}. Object: {d}. "` with only the present keys, in
/// that order, each followed by a space (the trailing space is part of the paper's text and
/// changes the tokens, so it is kept).
pub fn node_sentence(
    action: Option<&str>,
    actor: Option<&str>,
    location: Option<&str>,
    object: Option<&str>,
) -> String {
    let mut s = String::new();
    for (key, value) in [
        ("Action", action),
        ("Actor", actor),
        ("Location", location),
        ("Object", object),
    ] {
        if let Some(value) = value {
            s.push_str(key);
            s.push_str(": ");
            s.push_str(value);
            s.push_str(". ");
        }
    }
    s
}

/// The node sentence of a list of `(type, content)` items, `type` one of `action`, `actor`,
/// `location`, `object` (others are ignored). A later item of a type replaces an earlier one,
/// which is how the paper flattened a situation's boxes.
pub fn sentence_from_items<'a, I>(items: I) -> String
where
    I: IntoIterator<Item = (&'a str, &'a str)>,
{
    let (mut action, mut actor, mut location, mut object) = (None, None, None, None);
    for (kind, content) in items {
        match kind {
            "action" => action = Some(content),
            "actor" => actor = Some(content),
            "location" => location = Some(content),
            "object" => object = Some(content),
            _ => {}
        }
    }
    node_sentence(action, actor, location, object)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_keys_in_order_with_trailing_space() {
        assert_eq!(
            node_sentence(
                Some("Move to <Object>"),
                Some("Human"),
                Some("Top of rock pile"),
                Some("Large rock")
            ),
            "Action: Move to <Object>. Actor: Human. Location: Top of rock pile. Object: Large rock. "
        );
    }

    #[test]
    fn absent_keys_are_left_out() {
        assert_eq!(
            node_sentence(None, Some("Robot"), None, None),
            "Actor: Robot. "
        );
        assert_eq!(
            node_sentence(
                Some("Break <object> in <location>"),
                None,
                None,
                Some("Large rock")
            ),
            "Action: Break <object> in <location>. Object: Large rock. "
        );
        assert_eq!(node_sentence(None, None, None, None), "");
    }

    #[test]
    fn later_items_win() {
        let items = [
            ("object", "Small rock"),
            ("location", "Top of rock pile"),
            ("object", "Large rock"),
            ("unknown", "ignored"),
        ];
        assert_eq!(
            sentence_from_items(items),
            "Location: Top of rock pile. Object: Large rock. "
        );
    }
}
