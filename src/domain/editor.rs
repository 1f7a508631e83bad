//! The MATRX CP editor's message: what the study's GUI sends when a human presses
//! "Send". Each box arrives as the HTML of the items dropped into it; they become the
//! study's typed items and from there a CP, as the box format does.

use serde::Deserialize;
use utoipa::ToSchema;

use super::{PatternContent, StudyItem, StudyItemKind, StudyPattern, Text, ValidationError};

/// `{"name", "situation", "actionA", "actionB", "postsitu", "html_content"}`: one HTML
/// string per box; `actionA` holds the human's steps, `actionB` the robot's, `postsitu`
/// the end situation. `html_content` is the GUI's own copy of the boxes, not read.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[allow(non_snake_case)]
pub struct EditorMessage {
    #[schema(example = "Rock to the right")]
    pub name: Text,
    pub situation: Vec<String>,
    #[serde(default)]
    pub actionA: Vec<String>,
    #[serde(default)]
    pub actionB: Vec<String>,
    #[serde(default)]
    pub postsitu: Vec<String>,
    #[serde(default)]
    pub html_content: Option<String>,
}

impl EditorMessage {
    pub fn into_content(self) -> Result<PatternContent, ValidationError> {
        let boxes =
            |field: &str, boxes: &[String]| -> Result<Vec<Vec<StudyItem>>, ValidationError> {
                boxes
                    .iter()
                    .enumerate()
                    .map(|(i, html)| box_items(html, &format!("{field}[{i}]")))
                    .collect()
            };
        let study = StudyPattern {
            cp_num: None,
            participant: None,
            cp_name: self.name,
            ticks_lasted: None,
            round_num: None,
            timestamp: None,
            unix_timestamp: None,
            remaining_time: None,
            remaining_rocks: None,
            victim_harm: None,
            situation: boxes("situation", &self.situation)?,
            HumanAction: boxes("actionA", &self.actionA)?,
            RobotAction: boxes("actionB", &self.actionB)?,
            end_situation: boxes("postsitu", &self.postsitu)?,
        };
        study.into_content().map_err(|e| {
            // Name the editor's parts, not the box format's.
            let field = match e.field.as_str() {
                "HumanAction" => "actionA".to_owned(),
                "end_conditions" => "postsitu".to_owned(),
                other => other.to_owned(),
            };
            ValidationError::new(field, e.reason)
        })
    }
}

/// The items of one box, in order. An item is a `<div class="item KIND">`; its text is
/// its `<p>` texts with each `<i>X</i>` (the Left/Right toggle, the Object/Actor
/// choice, a task's empty slots) written `<X>`, which is how the study's export spells
/// them: `<Left> side of field`, `On top of <Object>`, `Pick up <object> in <location>`.
pub fn box_items(html: &str, field: &str) -> Result<Vec<StudyItem>, ValidationError> {
    let starts = item_starts(html);
    if starts.is_empty() {
        if strip_tags(html).trim().is_empty() {
            return Ok(Vec::new());
        }
        return Err(ValidationError::new(
            field,
            "expected the editor's item HTML (<div class=\"item …\">), found none",
        ));
    }
    let mut items = Vec::with_capacity(starts.len());
    for (n, &(start, ref kind)) in starts.iter().enumerate() {
        let end = starts.get(n + 1).map_or(html.len(), |next| next.0);
        let item_field = format!("{field}.items[{n}]");
        let kind = match kind.as_str() {
            "location" => StudyItemKind::Location,
            "object_cp" | "object" => StudyItemKind::Object,
            "actor" => StudyItemKind::Actor,
            "task" | "action" => StudyItemKind::Action,
            other => {
                return Err(ValidationError::new(
                    item_field,
                    format!("unknown item kind `{other}` (location, object_cp, actor, task)"),
                ));
            }
        };
        let text = item_text(&html[start..end]);
        let content = Text::parse(text.trim(), item_field.clone())
            .map_err(|e| ValidationError::new(item_field, format!("item text {}", e.reason)))?;
        items.push(StudyItem { kind, content });
    }
    Ok(items)
}

/// Byte offsets of each item's opening tag, with the kind from its class.
fn item_starts(html: &str) -> Vec<(usize, String)> {
    let mut starts = Vec::new();
    let mut from = 0;
    while let Some(found) = html[from..].find("<div") {
        let start = from + found;
        let Some(tag_len) = html[start..].find('>') else {
            break;
        };
        let tag = &html[start..start + tag_len];
        if let Some(class) = attribute(tag, "class") {
            let mut classes = class.split_whitespace();
            if classes.next() == Some("item")
                && let Some(kind) = classes.next()
            {
                starts.push((start, kind.to_owned()));
            }
        }
        from = start + tag_len;
    }
    starts
}

fn attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let at = tag.find(&format!("{name}="))? + name.len() + 1;
    let rest = &tag[at..];
    let quote = rest.chars().next().filter(|c| *c == '"' || *c == '\'')?;
    let rest = &rest[1..];
    rest.find(quote).map(|end| &rest[..end])
}

/// The `<p>` texts and `<i>` choices of one item's HTML, in document order.
fn item_text(html: &str) -> String {
    let mut out = String::new();
    let mut rest = html;
    loop {
        let p = rest.find("<p");
        let i = rest.find("<i>");
        let (at, is_p) = match (p, i) {
            (Some(p), Some(i)) => (p.min(i), p < i),
            (Some(p), None) => (p, true),
            (None, Some(i)) => (i, false),
            (None, None) => break,
        };
        rest = &rest[at..];
        let Some(open_end) = rest.find('>') else {
            break;
        };
        let close = if is_p { "</p" } else { "</i" };
        let body = &rest[open_end + 1..];
        let Some(body_end) = body.find(close) else {
            break;
        };
        let text = unescape(&strip_tags(&body[..body_end]));
        if is_p {
            out.push_str(&text);
        } else {
            out.push('<');
            out.push_str(text.trim());
            out.push('>');
        }
        rest = &body[body_end..];
        rest = rest.find('>').map_or("", |end| &rest[end + 1..]);
    }
    out.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn strip_tags(html: &str) -> String {
    let mut out = String::with_capacity(html.len());
    let mut in_tag = false;
    for c in html.chars() {
        match c {
            '<' => in_tag = true,
            '>' if in_tag => in_tag = false,
            c if !in_tag => out.push(c),
            _ => {}
        }
    }
    out
}

fn unescape(text: &str) -> String {
    text.replace("&nbsp;", " ")
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&#39;", "'")
        .replace("&amp;", "&")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::Condition;

    fn item(kind: &str, inner: &str) -> String {
        format!("<div class=\"item {kind}\" clonable=\"false\">\n  {inner}\n</div>")
    }

    fn text(s: &str) -> Option<Text> {
        Some(Text::parse(s, "t").unwrap())
    }

    #[test]
    fn items_read_as_the_study_spells_them() {
        let html = [
            item("location", r#"<button class="leftrightbutton" id="leftrightbutton2"><i>Right</i></button><p> side of field</p>"#),
            item("task", r#"<p>Pick up </p><div class="invulvakje"><i>object</i></div><p> in </p ><div class="invulvakje inv_loc"><i>location</i></div>"#),
            item("location", r#"<p>On top of </p><button class="variablebutton" id="variablebutton1"><i>Object</i></button>"#),
            item("object_cp", "<p>Large rock</p>"),
            item("actor", "<p>Robot</p>"),
        ]
        .concat();
        let items = box_items(&html, "situation[0]").unwrap();
        let read: Vec<(StudyItemKind, &str)> =
            items.iter().map(|i| (i.kind, i.content.as_str())).collect();
        assert_eq!(
            read,
            vec![
                (StudyItemKind::Location, "<Right> side of field"),
                (StudyItemKind::Action, "Pick up <object> in <location>"),
                (StudyItemKind::Location, "On top of <Object>"),
                (StudyItemKind::Object, "Large rock"),
                (StudyItemKind::Actor, "Robot"),
            ]
        );
        assert!(box_items("", "situation[1]").unwrap().is_empty());
        assert!(box_items("  \n ", "situation[1]").unwrap().is_empty());
    }

    #[test]
    fn a_message_becomes_a_cp_with_its_end_situation() {
        let message = EditorMessage {
            name: Text::parse("Rock to the right", "name").unwrap(),
            situation: vec![
                [item("object_cp", "<p>Large rock</p>"), item("actor", "<p>Robot</p>"), item("location", "<p>Top of rock pile</p>")].concat(),
                String::new(),
            ],
            actionA: vec![String::new(), String::new()],
            actionB: vec![
                [item("task", r#"<p>Pick up </p><div class="invulvakje"><i>object</i></div><p> in </p><div class="invulvakje inv_loc"><i>location</i></div>"#), item("object_cp", "<p>Large rock</p>")].concat(),
                [item("task", r#"<p>Drop </p><div class="invulvakje"><i>object</i></div><p> in </p><div class="invulvakje inv_loc"><i>location</i></div>"#), item("location", r#"<button class="leftrightbutton"><i>Right</i></button><p> side of field</p>"#)].concat(),
            ],
            postsitu: vec![[item("object_cp", "<p>Large rock</p>"), item("location", r#"<button class="leftrightbutton"><i>Right</i></button><p> side of field</p>"#)].concat()],
            html_content: Some("{}".to_owned()),
        };
        let content = message.into_content().unwrap();
        let at = |object: Option<&str>, actor: Option<&str>, location: &str| Condition {
            object: object.and_then(text),
            location: text(location),
            actor: actor.and_then(text),
        };
        assert_eq!(
            content.situation,
            vec![
                at(Some("Large rock"), None, "Top of rock pile"),
                at(None, Some("Robot"), "Top of rock pile"),
            ]
        );
        assert_eq!(
            content.end_conditions,
            vec![at(Some("Large rock"), None, "<Right> side of field")]
        );
        assert_eq!(content.steps.len(), 2);
        let drop = content.steps[1].robot.as_ref().unwrap();
        assert_eq!(drop.action, text("Drop <object> in <location>"));
        assert_eq!(drop.location, text("<Right> side of field"));
        assert!(content.steps[0].human.is_none());
    }

    #[test]
    fn malformed_parts_are_named() {
        let base = || EditorMessage {
            name: Text::parse("x", "name").unwrap(),
            situation: vec![item("object_cp", "<p>Large rock</p>")],
            actionA: vec![String::new()],
            actionB: vec![item("task", "<p>Pick up</p>")],
            postsitu: vec![],
            html_content: None,
        };
        let mut m = base();
        m.actionB.push("just words".to_owned());
        m.actionA.push(String::new());
        assert_eq!(m.into_content().unwrap_err().field, "actionB[1]");
        let mut m = base();
        m.postsitu = vec![item("colour", "<p>red</p>")];
        assert_eq!(m.into_content().unwrap_err().field, "postsitu[0].items[0]");
        let mut m = base();
        m.situation = vec![item("actor", "<p>  </p>")];
        assert_eq!(m.into_content().unwrap_err().field, "situation[0].items[0]");
        let mut m = base();
        m.situation = vec![String::new()];
        assert_eq!(m.into_content().unwrap_err().field, "situation");
        let mut m = base();
        m.actionA = vec![String::new(), String::new()];
        assert_eq!(m.into_content().unwrap_err().field, "actionA");
        assert!(base().into_content().is_ok());
    }
}
