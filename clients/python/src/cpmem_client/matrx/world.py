"""Facts from a MATRX state, in the words the study's robot used for its world.

MATRX names objects by id (`large1`, `brownlong1`, `Part_t1_long1`); no CP ever says
those. The study's robot recognised objects by their properties and placed them in a
handful of areas of the rock pile. This module does the same, with tables the user
extends: `objects` and `actors` map a word to a predicate over an object's properties
(first match wins), `footprint` says which cells an object covers, `RockPile` holds the
geometry. It needs no MATRX import: a `State` or any mapping of id -> properties works.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Dict, FrozenSet, Iterable, List, Mapping, NamedTuple, Optional, Tuple

Obj = Mapping[str, Any]
Predicate = Callable[[Obj], bool]
Cell = Tuple[int, int]

TOP = "Top of rock pile"
ABOVE = "Above rock pile"
BOTTOM = "Bottom of rock pile"
LEFT_PILE = "Left side of rock pile"
RIGHT_PILE = "Right side of rock pile"
LEFT_FIELD = "Left side of field"
RIGHT_FIELD = "Right side of field"
ON_TOP_OF = "On top of "

SMALL_ROCK = "Small rock"
LARGE_ROCK = "Large rock"
BROWN_ROCK = "Brown rock"
HUMAN = "Human"
ROBOT = "Robot"
VICTIM = "Victim"


def inherits(obj: Obj, class_name: str) -> bool:
    """MATRX lists an object's class and its bases in `class_inheritance`."""
    return class_name in (obj.get("class_inheritance") or ())


# The study's robot: the brown rock is the obstruction, a large rock is large, movable
# and a LargeObject, a small rock is an object named rock1 (its parts of large rocks
# carry `bound_to` and are not rocks of their own).
STUDY_OBJECTS: Dict[str, Predicate] = {
    BROWN_ROCK: lambda o: o.get("obstruction") is True,
    LARGE_ROCK: lambda o: o.get("large") is True and o.get("is_movable") is True and inherits(o, "LargeObject"),
    SMALL_ROCK: lambda o: o.get("name") == "rock1",
}

# The participant's avatar is MATRX's human agent; the victim is the agent named Victim.
# The robot is the agent reading the state (its own id).
STUDY_ACTORS: Dict[str, Predicate] = {
    HUMAN: lambda o: inherits(o, "HumanAgentBrain"),
    VICTIM: lambda o: o.get("name") == VICTIM,
}


def study_footprint(obj: Obj) -> Tuple[int, int]:
    """(width, height) in cells: the study's long rocks lie 4 x 1, vertical ones 1 x 4,
    other large and brown rocks are 2 x 2, everything else one cell."""
    if obj.get("long"):
        return (4, 1)
    if obj.get("vert"):
        return (1, 4)
    if obj.get("large") or obj.get("obstruction"):
        return (2, 2)
    return (1, 1)


@dataclass(frozen=True)
class RockPile:
    """Where the pile is: columns `left`..`right`, its lowest row `floor` (y grows
    downwards, as in MATRX), columns up to `split` are its left side, and the cells the
    victim lies in. The defaults are the study's 20 x 12 world."""

    left: int = 5
    right: int = 15
    floor: int = 10
    split: int = 9
    victim: FrozenSet[Cell] = field(
        default_factory=lambda: frozenset((x, y) for x in range(8, 12) for y in (9, 10))
    )
    victim_areas: Tuple[str, ...] = (BOTTOM,)

    def side(self, x: int) -> Optional[str]:
        """The field side for a column outside the pile, else None."""
        if x < self.left:
            return LEFT_FIELD
        if x > self.right:
            return RIGHT_FIELD
        return None


class Seen(NamedTuple):
    """One thing in the world, named in the study's words."""

    obj_id: str
    word: str
    is_actor: bool
    location: Cell
    areas: Tuple[str, ...]


class WorldView:
    """What the robot sees in one tick: `facts` to send, and `seen` to act on."""

    __slots__ = ("facts", "seen")

    def __init__(self, facts: List[Dict[str, Any]], seen: List[Seen]):
        self.facts = facts
        self.seen = seen

    def find(self, word: str, area: Optional[str] = None) -> List[Seen]:
        """Things called `word` (e.g. "Small rock"), optionally only those in `area`."""
        w = word.casefold()
        return [s for s in self.seen if s.word.casefold() == w and (area is None or _has_area(s, area))]

    def actor(self, word: str) -> Optional[Seen]:
        for s in self.seen:
            if s.is_actor and s.word == word:
                return s
        return None


def _norm_area(area: str) -> str:
    # The editor writes toggles and slots in brackets ("<Left> side of field"); the
    # areas here are plain words. Compare without them and without case.
    return area.replace("<", "").replace(">", "").casefold().strip()


def _has_area(s: Seen, area: str) -> bool:
    a = _norm_area(area)
    return any(_norm_area(x) == a for x in s.areas)


def _objects_of(state: Any) -> Mapping[str, Obj]:
    as_dict = getattr(state, "as_dict", None)
    return as_dict() if callable(as_dict) else state


def _own_id(state: Any) -> Optional[str]:
    get_self = getattr(state, "get_self", None)
    if callable(get_self):
        me = get_self()
        if isinstance(me, Mapping):
            return me.get("obj_id")
    return None


def _classify(obj: Obj, table: Mapping[str, Predicate]) -> Optional[str]:
    for word, holds in table.items():
        if holds(obj):
            return word
    return None


class WorldReader:
    """Turns a MATRX state into cpmem facts. Every table is the caller's to replace or
    extend: `WorldReader(objects={**STUDY_OBJECTS, "Tree": lambda o: o.get("tree")})`."""

    def __init__(
        self,
        objects: Optional[Mapping[str, Predicate]] = None,
        actors: Optional[Mapping[str, Predicate]] = None,
        pile: Optional[RockPile] = None,
        footprint: Callable[[Obj], Tuple[int, int]] = study_footprint,
        robot_word: str = ROBOT,
        skip_carried: bool = True,
    ):
        self.objects = dict(STUDY_OBJECTS if objects is None else objects)
        self.actors = dict(STUDY_ACTORS if actors is None else actors)
        self.pile = pile or RockPile()
        self.footprint = footprint
        self.robot_word = robot_word
        self.skip_carried = skip_carried

    def read(self, state: Any, self_id: Optional[str] = None) -> WorldView:
        """`state` is a MATRX `State` (the robot's own id comes from it) or a mapping
        of object id -> properties (then pass `self_id` for the robot)."""
        objs = _objects_of(state)
        me = self_id if self_id is not None else _own_id(state)
        rocks: List[Tuple[str, str, Cell, int, int]] = []
        agents: List[Tuple[str, str, Cell]] = []
        occupied: Dict[Cell, str] = {}
        # Per column, the highest and the lowest occupied row: enough to tell whether
        # anything lies above or below a rock.
        highest: Dict[int, int] = {}
        lowest: Dict[int, int] = {}
        objects, actors, footprint = self.objects, self.actors, self.footprint
        for obj_id, obj in objs.items():
            if type(obj) is not dict and not isinstance(obj, Mapping):
                continue
            loc = obj.get("location")
            if loc is None or obj_id == "World":
                continue
            cell = (int(loc[0]), int(loc[1]))
            if obj_id == me:
                agents.append((obj_id, self.robot_word, cell))
                continue
            if obj.get("isAgent"):
                word = _classify(obj, actors)
                if word is not None:
                    agents.append((obj_id, word, cell))
                continue
            if self.skip_carried and obj.get("carried_by"):
                continue
            word = _classify(obj, objects)
            if word is None:
                continue
            w, h = footprint(obj)
            x0, y0 = cell
            for x in range(x0, x0 + w):
                for y in range(y0, y0 + h):
                    occupied[(x, y)] = word
                if highest.get(x, y0) >= y0:
                    highest[x] = y0
                if lowest.get(x, y0 + h - 1) <= y0 + h - 1:
                    lowest[x] = y0 + h - 1
            rocks.append((obj_id, word, cell, w, h))

        seen: List[Seen] = []
        facts: List[Dict[str, Any]] = []
        sent = set()
        for obj_id, word, cell, w, h in rocks:
            areas = self._rock_areas(cell, w, h, occupied, highest, lowest)
            seen.append(Seen(obj_id, word, False, cell, areas))
            key = (False, word, areas)
            if key not in sent:  # ten small rocks on top of the pile are one fact
                sent.add(key)
                facts.append({"object": word, "location": list(areas)})
        for obj_id, word, cell in agents:
            areas = self.pile.victim_areas if word == VICTIM else self._agent_areas(cell, occupied, highest)
            seen.append(Seen(obj_id, word, True, cell, areas))
            key = (True, word, areas)
            if key not in sent:
                sent.add(key)
                facts.append({"actor": word, "location": list(areas)})
        return WorldView(facts, seen)

    def _rock_areas(
        self,
        cell: Cell,
        w: int,
        h: int,
        occupied: Mapping[Cell, str],
        highest: Mapping[int, int],
        lowest: Mapping[int, int],
    ) -> Tuple[str, ...]:
        pile = self.pile
        x0, top = cell
        outside = pile.side(x0)
        if outside is not None:
            return (outside,)
        bottom = top + h - 1
        columns = range(x0, x0 + w)
        areas: List[str] = []
        # Top: nothing above it in its columns; bottom: nothing under it down to the floor.
        if all(highest[x] >= top for x in columns):
            areas.append(TOP)
        if all(self._free_below(x, bottom, occupied, lowest) for x in columns):
            areas.append(BOTTOM)
        for x in columns:
            below = occupied.get((x, bottom + 1))
            if below is not None:
                on = ON_TOP_OF + below
                if on not in areas:
                    areas.append(on)
        victim = pile.victim
        if victim and any((x, y) in victim for x in columns for y in range(top, bottom + 2)):
            areas.append(ON_TOP_OF + VICTIM)
        areas.append(LEFT_PILE if x0 <= pile.split else RIGHT_PILE)
        return tuple(areas)

    def _free_below(self, x: int, bottom: int, occupied: Mapping[Cell, str], lowest: Mapping[int, int]) -> bool:
        lo = lowest[x]
        if lo <= bottom:
            return True
        floor = self.pile.floor
        if lo <= floor:
            return False
        # Something lies below the floor: only the rows down to the floor count.
        return not any((x, y) in occupied for y in range(bottom + 1, floor + 1))

    def _agent_areas(self, cell: Cell, occupied: Mapping[Cell, str], highest: Mapping[int, int]) -> Tuple[str, ...]:
        pile = self.pile
        outside = pile.side(cell[0])
        if outside is not None:
            return (outside,)
        x, y = cell
        areas: List[str] = []
        if highest.get(x, pile.floor + 1) > y:
            areas.append(ABOVE)
            below = occupied.get((x, y + 1))
            if below is not None:
                # Standing on the highest rock of its column: on top of the pile.
                areas.append(TOP)
                areas.append(ON_TOP_OF + below)
        areas.append(LEFT_PILE if x <= pile.split else RIGHT_PILE)
        return tuple(areas)


def study_distance(state: Any, pile: Optional[RockPile] = None, cells: Optional[Iterable[Cell]] = None) -> int:
    """The study's distance to the goal: how many cells of the pile still hold
    something (the reward counts its decrease as progress)."""
    pile = pile or RockPile()
    wanted = set(cells) if cells is not None else {
        (x, y) for x in range(pile.left, pile.right + 1) for y in range(0, pile.floor + 1)
    }
    n = 0
    for obj_id, obj in _objects_of(state).items():
        if obj_id == "World" or not isinstance(obj, Mapping) or obj.get("isAgent") or obj.get("carried_by"):
            continue
        loc = obj.get("location")
        if loc is not None and (int(loc[0]), int(loc[1])) in wanted and obj.get("is_movable"):
            n += 1
    return n
