"""The MATRX CP editor's message: `{"name", "situation", "actionA", "actionB",
"postsitu", "html_content"}`, each of the four lists holding one box's HTML. cpmem parses
that HTML itself (POST /v1/episodes/{id}/cps takes the message as it is), so an agent
only needs to recognise the message and forward it.

`editor_message` writes such a message from plain items, the way the editor's drag and
drop produces it; scripted participants and tests use it."""

from __future__ import annotations

import html
import json
import re
from typing import Any, Dict, List, Mapping, Sequence, Tuple

EDITOR_KEYS = ("name", "situation", "actionA", "actionB", "postsitu", "html_content")

Item = Tuple[str, str]  # (kind, text): kind is location, object, actor or task
Box = Sequence[Item]

_KIND_CLASS = {"location": "location", "object": "object_cp", "actor": "actor", "task": "task"}
_SLOT = re.compile(r"<([^<>]+)>")


def is_editor_message(content: Any) -> bool:
    """The editor's CP message is a mapping with the human's and the robot's rows."""
    return isinstance(content, Mapping) and "actionA" in content and "actionB" in content and "name" in content


def _item_html(kind: str, text: str) -> str:
    try:
        css = _KIND_CLASS[kind]
    except KeyError:
        raise ValueError(f"an editor item is one of {', '.join(_KIND_CLASS)}, not {kind!r}") from None
    parts: List[str] = []
    at = 0
    for m in _SLOT.finditer(text):
        if m.start() > at:
            parts.append(f"<p>{html.escape(text[at:m.start()])}</p>")
        slot = html.escape(m.group(1))
        if slot in ("Left", "Right"):
            parts.append(f'<button class="leftrightbutton"><i>{slot}</i></button>')
        elif slot[:1].isupper():  # the On top of / Move to toggle: Object, Actor, Location
            parts.append(f'<button class="variablebutton"><i>{slot}</i></button>')
        else:  # an action's slot to fill: object, location
            extra = " inv_loc" if slot == "location" else ""
            parts.append(f'<div class="invulvakje{extra}"><i>{slot}</i></div>')
        at = m.end()
    if at < len(text):
        parts.append(f"<p>{html.escape(text[at:])}</p>")
    return f'<div class="item {css}" clonable="false">{"".join(parts)}</div>'


def box_html(box: Box) -> str:
    """One box as the editor sends it: its dropped items in order."""
    return "".join(_item_html(kind, text) for kind, text in box)


def editor_message(
    name: str,
    situation: Sequence[Box],
    human: Sequence[Box] = (),
    robot: Sequence[Box] = (),
    end: Sequence[Box] = (),
) -> Dict[str, Any]:
    """The message the editor sends for a CP. The editor always has as many human as
    robot rows (an empty row is an empty string); this pads the shorter side."""
    rows = max(len(human), len(robot))
    action_a = [box_html(b) for b in human] + [""] * (rows - len(human))
    action_b = [box_html(b) for b in robot] + [""] * (rows - len(robot))
    situ = [box_html(b) for b in situation]
    post = [box_html(b) for b in end]
    stored = {"situation": "".join(situ), "actionA": "".join(action_a), "actionB": "".join(action_b), "postsitu": "".join(post)}
    return {
        "name": name,
        "situation": situ,
        "actionA": action_a,
        "actionB": action_b,
        "postsitu": post,
        "html_content": json.dumps(stored),
    }
