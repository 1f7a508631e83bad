"""A small urban-search-and-rescue world of our own, for testing the robot's memory
under MATRX 2.3.3: a rock pile of small rocks, a large rock and a brown rock lying on a
victim; a scripted participant who digs on the left and, at a given tick, defines a CP
in the editor; and a robot whose memory is `cpmem_client.matrx.RobotMemory`.

The geometry follows the adapter's default `RockPile` (columns 5-15, floor row 10, the
victim under the middle), so the robot reads this world with the adapter's defaults.
Everything the robot and the participant did is kept in `Record` for the test to check.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

from matrx import WorldBuilder
from matrx.actions.move_actions import MoveEast, MoveNorth, MoveSouth, MoveWest
from matrx.actions.object_actions import DropObject, GrabObject
from matrx.agents import AgentBrain, HumanAgentBrain
from matrx.messages import Message
from matrx.objects import EnvObject

from cpmem_client import AgentState
from cpmem_client.matrx import RobotMemory, StudyReward, editor_message, study_distance
from cpmem_client.matrx.world import LEFT_FIELD, RIGHT_FIELD, _norm_area

WIDTH, HEIGHT = 20, 12
LANE = 1  # the empty row above the pile both agents walk along
LEFT_DUMP = (2, LANE)  # where the participant drops the rocks it digs out
RIGHT_DUMP = (17, LANE)  # where the robot drops its rocks
HOME = (15, LANE)
HUMAN_COLUMNS = (5, 6, 7)


class LargeObject(EnvObject):
    """A large rock: the adapter recognises it by `large`, `is_movable` and this class."""

    def __init__(self, location, name, **properties):
        super().__init__(location, name, class_callable=LargeObject, **properties)


class ObstructionObject(EnvObject):
    """The brown rock: it cannot be moved."""

    def __init__(self, location, name, **properties):
        super().__init__(location, name, class_callable=ObstructionObject, **properties)


class VictimBrain(AgentBrain):
    def decide_on_action(self, state):
        return None, {}


def _pile() -> Dict[Tuple[int, int], str]:
    """cell -> kind for the pile: small rocks everywhere but the victim's cells, a 4 x 1
    brown rock on the victim and a 2 x 2 large rock on the right."""
    cells: Dict[Tuple[int, int], str] = {}
    for x in range(5, 16):
        for y in range(6, 11):
            if 8 <= x <= 11 and y >= 8:
                continue  # the victim (rows 9-10) and the brown rock (row 8)
            cells[(x, y)] = "small"
    cells[(8, 8)] = "brown"
    for x in range(8, 12):
        cells[(x, 7)] = "small"
    for cell in ((12, 4), (13, 4), (12, 5), (13, 5)):
        cells.pop(cell, None)
    cells[(12, 4)] = "large"
    return cells


def _step_towards(here: Tuple[int, int], there: Tuple[int, int]) -> Optional[str]:
    """One move along the lane: up to the lane, across, then down."""
    (x, y), (tx, ty) = here, there
    if x != tx and y != LANE:
        return MoveNorth.__name__ if y > LANE else MoveSouth.__name__
    if x != tx:
        return MoveEast.__name__ if tx > x else MoveWest.__name__
    if y != ty:
        return MoveSouth.__name__ if ty > y else MoveNorth.__name__
    return None


@dataclass
class Record:
    """What happened, tick by tick, for the test's assertions."""

    preload: List[str] = field(default_factory=list)
    preload_source: Optional[str] = None
    ticks: List[Dict[str, Any]] = field(default_factory=list)
    starts: List[Tuple[int, str]] = field(default_factory=list)
    stops: List[Tuple[int, str, Optional[str]]] = field(default_factory=list)
    actions: List[Tuple[int, str, str]] = field(default_factory=list)  # (tick, cp name, what the robot did)
    steps_done: List[Tuple[int, str, int]] = field(default_factory=list)  # (tick, cp name, step index)
    rewards: List[Tuple[int, str, Dict[str, Any], Optional[Dict[str, Any]]]] = field(default_factory=list)
    stored: List[Tuple[int, Optional[str]]] = field(default_factory=list)  # (tick, id of the stored CP)
    sent_cp: Optional[Tuple[int, str]] = None  # (tick the participant sent it, its name)
    outcome: Optional[Dict[str, Any]] = None
    final: Optional[Dict[str, Any]] = None
    tick_ms: List[float] = field(default_factory=list)


class ScriptedHuman(HumanAgentBrain):
    """Presses the study's keys (arrows, `b` to pick up, `n` to drop): walks to one of
    the left columns (once they are dug out, the leftmost column with rocks), digs out
    its top rock, carries it to the left of the field, rests a few ticks there, and
    again. At `send_cp_at` it sends the editor's CP message."""

    def __init__(self, record: Record, cp_message: Dict[str, Any], send_cp_at: int, rest: int = 6):
        super().__init__(max_carry_objects=1, grab_range=1)
        self.record = record
        self.cp_message = cp_message
        self.send_cp_at = send_cp_at
        self.rest = rest
        self.resting = 0
        self.column = 0
        self.tick_no = 0

    def filter_user_input(self, user_input):
        self.tick_no += 1
        if self.tick_no == self.send_cp_at:
            self.send_message(Message(content=self.cp_message, from_id=self.agent_id, to_id=None))
            self.record.sent_cp = (self.tick_no, self.cp_message["name"])
        key = self._key()
        return [key] if key else []

    def _key(self) -> Optional[str]:
        me = self.state[self.agent_id]
        here = tuple(me["location"])
        carrying = bool(me.get("is_carrying"))
        if carrying:
            if here == LEFT_DUMP:
                self.resting = self.rest
                return "n"
            return _arrow(_step_towards(here, LEFT_DUMP))
        if self.resting > 0:
            self.resting -= 1
            return None
        x = HUMAN_COLUMNS[self.column % len(HUMAN_COLUMNS)]
        top = self._top_of(x)
        if top is None:  # dug out: the next column with rocks, the leftmost first
            dug = [c for c in range(5, 16) if self._top_of(c) is not None]
            if not dug:
                return None
            x = dug[0]
            top = self._top_of(x)
        target = (x, top - 1)
        if here == target:
            self.column += 1
            return "b"
        return _arrow(_step_towards(here, target))

    def _top_of(self, x: int) -> Optional[int]:
        ys = [
            o["location"][1]
            for o in self.state.as_dict().values()
            if isinstance(o, dict) and o.get("is_movable") and not o.get("isAgent")
            and not o.get("carried_by") and o.get("location") and o["location"][0] == x
        ]
        return min(ys) if ys else None


_ARROWS = {
    MoveNorth.__name__: "ArrowUp",
    MoveSouth.__name__: "ArrowDown",
    MoveEast.__name__: "ArrowRight",
    MoveWest.__name__: "ArrowLeft",
}


def _arrow(move: Optional[str]) -> Optional[str]:
    return _ARROWS.get(move) if move else None


KEYS = {
    "ArrowUp": MoveNorth.__name__,
    "ArrowDown": MoveSouth.__name__,
    "ArrowRight": MoveEast.__name__,
    "ArrowLeft": MoveWest.__name__,
    "b": GrabObject.__name__,
    "n": DropObject.__name__,
}

AREA_TARGETS = {_norm_area(RIGHT_FIELD): RIGHT_DUMP, _norm_area(LEFT_FIELD): LEFT_DUMP}


class MemoryRobot(AgentBrain):
    """The robot: cpmem is its memory. It follows the CP cpmem starts, step by step
    (picking up and dropping rocks, standing still), reports the study's reward when a
    CP stops and the outcome on the round's last tick. Without a CP it carries what it
    holds to the right of the field and waits there."""

    def __init__(self, memory: RobotMemory, record: Record, last_tick: int):
        super().__init__()
        self.memory = memory
        self.record = record
        self.last_tick = last_tick
        self.reward = StudyReward()
        self.first_distance = 0
        self.human_at: Optional[Tuple[int, int]] = None
        self.human_still = 0
        self.robot_removed = 0
        self.human_removed = 0
        self.tick_no = 0
        self.grabbed: Optional[str] = None  # the rock the robot reached for

    def initialize(self):
        super().initialize()
        self.memory.initialize()
        self.record.preload = [p.name for p in self.memory.preload]
        self.record.preload_source = self.memory.episode.preload_source if self.memory.episode else None

    def _agent_state(self, state, distance: int) -> AgentState:
        first = max(self.first_distance, 1)
        quartile = min(4, 1 + (4 * distance) // (first + 1))
        if self.robot_removed > self.human_removed + 1:
            more = "robot"
        elif self.human_removed > self.robot_removed + 1:
            more = "human"
        else:
            more = "equal"
        return AgentState(quartile, more, self.human_still >= 3)

    def decide_on_action(self, state):
        self.tick_no += 1
        tick_no = self.tick_no
        for content in self.received_messages:
            stored = self.memory.handle_message(content)
            if stored is not None or isinstance(content, dict):
                self.record.stored.append((tick_no, stored.id if stored else None))
        self.received_messages.clear()

        distance = study_distance(state)
        if self.first_distance == 0:
            self.first_distance = distance
        self._watch_human(state)
        agent_state = self._agent_state(state, distance)
        self.reward.tick(distance, idle=self.previous_action is None)

        t0 = time.perf_counter()
        tick = self.memory.tick(state, agent_state)
        self.record.tick_ms.append((time.perf_counter() - t0) * 1000)
        result = tick.result
        self.record.ticks.append(
            {
                "tick": tick_no,
                "answered": result is not None,
                "matches": [(m.id, m.name, m.source) for m in result.matches] if result else [],
                "decision": result.decision if result else None,
                "unknown": list(result.unknown) if result else [],
                "facts": tick.view.facts,
                "running": tick.running.cp.name if tick.running else None,
                "running_id": tick.running.cp.id if tick.running else None,
            }
        )
        if tick.stopped is not None:
            run = tick.stopped
            self.record.stops.append((tick_no, run.cp.name, tick.stop_reason))
            value = self.reward.value()
            answer = self.memory.reward(value, run=run)
            self.record.rewards.append((tick_no, run.cp.name, run.start_state.to_json(), answer))
        if tick.started is not None:
            self.record.starts.append((tick_no, tick.started.cp.name))
            self.reward.start(distance)

        if tick_no >= self.last_tick and not self.memory.finished:
            self._finish(state, distance)
            return None, {}

        run = self.memory.running
        if run is not None:
            self._check_human(run, tick.view)
            action = run.robot_action
            if action is not None:
                return self._do(run, action, state, tick.view)
        return self._carry_home(state)

    def _finish(self, state, distance: int) -> None:
        remaining = distance
        success = remaining == 0
        run = self.memory.running
        if run is not None:
            answer = self.memory.reward(self.reward.value(success), run=run)
            self.record.rewards.append((self.tick_no, run.cp.name, run.start_state.to_json(), answer))
        self.record.final = {"time_elapsed": self.tick_no, "remaining_rocks": remaining, "victim_harm": 0,
                             "success": success}
        self.record.outcome = self.memory.finish(**self.record.final)

    def _watch_human(self, state) -> None:
        humans = [o for o in state.as_dict().values() if isinstance(o, dict) and "HumanAgentBrain" in (o.get("class_inheritance") or ())]
        if not humans:
            return
        here = tuple(humans[0]["location"])
        if here == self.human_at:
            self.human_still += 1
        else:
            self.human_at, self.human_still = here, 0
        if humans[0].get("is_carrying") and here == LEFT_DUMP:
            self.human_removed += 1

    def _check_human(self, run, view) -> None:
        expected = run.human_action
        if expected is None:
            return
        human = view.actor("Human")
        if expected.location is None or (human is not None and _norm_area(expected.location) in {_norm_area(a) for a in human.areas}):
            run.human_did()
            self.record.steps_done.append((self.tick_no, run.cp.name, run.index))

    def _done(self, run, what: str) -> None:
        self.record.actions.append((self.tick_no, run.cp.name, what))
        run.robot_did()
        self.record.steps_done.append((self.tick_no, run.cp.name, run.index))

    def _do(self, run, action, state, view):
        me = state[self.agent_id]
        here = tuple(me["location"])
        carrying = me.get("is_carrying") or []
        verb = (action.action or "").casefold()
        if verb.startswith("pick up"):
            if self.grabbed is not None and any(c["obj_id"] == self.grabbed for c in carrying):
                self.grabbed = None
                self.robot_removed += 1
                self._done(run, "picked up")
                return None, {}
            if carrying:  # hands full of something else: put it down first
                return self._carry_home(state)
            candidates = view.find(action.object or "", action.location)
            if not candidates:
                self._done(run, "found nothing to pick up")
                return None, {}
            target = min(candidates, key=lambda s: (s.location[1], s.location[0]))
            self.grabbed = target.obj_id
            return GrabObject.__name__, {"object_id": target.obj_id, "grab_range": 100, "max_objects": 1}
        if verb.startswith("drop"):
            if not carrying:
                self._done(run, "dropped")
                return None, {}
            return self._go_and(run, here, action.location, DropObject.__name__, {"object_id": carrying[0]["obj_id"]})
        if verb.startswith("stand still") or verb.startswith("move"):
            goal = AREA_TARGETS.get(_norm_area(action.location or ""), here)
            if here == goal:
                self._done(run, "stood still")
                return None, {}
            return _step_towards(here, goal), {}
        self._done(run, f"skipped {action.action}")
        return None, {}

    def _go_and(self, run, here, location, act: str, kwargs):
        goal = AREA_TARGETS.get(_norm_area(location or ""), RIGHT_DUMP)
        if here == goal:
            self.record.actions.append((self.tick_no, run.cp.name, act))
            return act, kwargs
        return _step_towards(here, goal), {}

    def _carry_home(self, state):
        me = state[self.agent_id]
        here = tuple(me["location"])
        carrying = me.get("is_carrying") or []
        if carrying:
            if here == RIGHT_DUMP:
                return DropObject.__name__, {"object_id": carrying[0]["obj_id"]}
            return _step_towards(here, RIGHT_DUMP), {}
        return (_step_towards(here, HOME), {}) if here != HOME else (None, {})


def build_world(memory: RobotMemory, record: Record, ticks: int, cp_message: Dict[str, Any], send_cp_at: int,
                tick_duration: float = 0.0) -> WorldBuilder:
    builder = WorldBuilder(shape=[WIDTH, HEIGHT], tick_duration=tick_duration, simulation_goal=ticks,
                           run_matrx_api=False, run_matrx_visualizer=False, random_seed=1)
    for cell, kind in sorted(_pile().items()):
        if kind == "small":
            builder.add_object(cell, name="rock1", is_movable=True, is_traversable=True)
        elif kind == "large":
            builder.add_object(cell, name="large1", callable_class=LargeObject, large=True, is_movable=True,
                               is_traversable=True)
        else:
            builder.add_object(cell, name="brownlong1", callable_class=ObstructionObject, obstruction=True,
                               long=True, is_movable=False, is_traversable=True)
    builder.add_agent((9, 9), VictimBrain(), name="Victim", is_traversable=True)
    builder.add_human_agent((2, LANE), ScriptedHuman(record, cp_message, send_cp_at), name="Human",
                            key_action_map=KEYS, is_traversable=True)
    builder.add_agent(HOME, MemoryRobot(memory, record, last_tick=ticks - 1), name="Robot", is_traversable=True)
    return builder


def the_participants_cp(name: str) -> Dict[str, Any]:
    """The CP the participant defines mid-round, as the editor sends it: when the large
    rock is on top of the pile, the human stands still on the left while the robot takes
    the large rock to the right of the field."""
    return editor_message(
        name,
        situation=[[("object", "Large rock"), ("location", "Top of rock pile")]],
        human=[[("task", "Stand still in <location>"), ("location", "<Left> side of field")]],
        robot=[
            [("task", "Pick up <object> in <location>"), ("object", "Large rock"), ("location", "Top of rock pile")],
            [("task", "Drop <object> in <location>"), ("object", "Large rock"), ("location", "<Right> side of field")],
        ],
        end=[[("object", "Large rock"), ("location", "<Right> side of field")]],
    )


def run(builder: WorldBuilder) -> None:
    builder.startup()
    for world in builder.worlds(nr_of_worlds=1):
        world.run(builder.api_info)
