"""cpmem_client.matrx without a server (and without MATRX): the world's words, the
editor's message, stepping through a CP, the reward, and a memory that never raises
when cpmem is away or silent."""

from __future__ import annotations

import json
import logging
import socket

import pytest

from cpmem_client import AgentState, Pattern
from cpmem_client.matrx import (
    STUDY_OBJECTS,
    CpRun,
    RobotMemory,
    RockPile,
    StudyReward,
    WorldReader,
    editor_message,
    is_editor_message,
    study_distance,
)


def rock(name="rock1", x=0, y=0, **props):
    return {"name": name, "location": (x, y), "is_movable": True, **props}


def large(x, y, **props):
    return rock("large1", x, y, large=True, class_inheritance=["LargeObject", "EnvObject"], **props)


def brown(x, y):
    return {"name": "brownlong1", "location": (x, y), "is_movable": False, "obstruction": True, "long": True,
            "class_inheritance": ["ObstructionObject", "EnvObject"]}


def agent(name, x, y, *classes):
    return {"name": name, "location": (x, y), "isAgent": True, "class_inheritance": [*classes, "AgentBrain"]}


# A pile in the study's geometry: x 5..15, floor row 10, victim under the middle.
WORLD = {
    "World": {"nr_ticks": 3},
    "large1": large(12, 5),  # 2 x 2, on the small rocks of row 7
    "rock_a": rock(x=12, y=7),
    "rock_b": rock(x=13, y=7),
    "rock_c": rock(x=5, y=10),  # alone in its column: top and bottom
    "brownlong1": brown(8, 8),  # 4 x 1, on the victim
    "rock_d": rock(x=9, y=7),  # on the brown rock
    "Part_t1_long1": {"name": "Part_t1_long1", "location": (8, 8), "bound_to": "brownlong1", "is_movable": True},
    "rock_far": rock(x=2, y=3),
    "rock_held": rock(x=17, y=1, carried_by=["robot"]),
    "human": agent("Human", 3, 1, "ScriptedHuman", "HumanAgentBrain"),
    "robot": agent("Robot", 12, 4, "MemoryRobot"),
    "victim": agent("Victim", 9, 9, "VictimBrain"),
}


def areas(view, obj_id):
    return [s.areas for s in view.seen if s.obj_id == obj_id][0]


def test_objects_are_named_by_property_in_the_study_words():
    view = WorldReader().read(WORLD, self_id="robot")
    words = {s.obj_id: s.word for s in view.seen}
    assert words["large1"] == "Large rock" and words["brownlong1"] == "Brown rock"
    assert words["rock_a"] == "Small rock" and words["human"] == "Human" and words["robot"] == "Robot"
    assert words["victim"] == "Victim"
    assert "Part_t1_long1" not in words and "rock_held" not in words  # parts and carried rocks are not rocks
    sent = json.dumps(view.facts)
    for matrx_id in ("large1", "brownlong1", "Part_t1_long1", "rock_a"):
        assert matrx_id not in sent


def test_locations_are_the_study_areas():
    view = WorldReader().read(WORLD, self_id="robot")
    assert areas(view, "large1") == ("Top of rock pile", "On top of Small rock", "Right side of rock pile")
    assert areas(view, "rock_a") == ("Bottom of rock pile", "Right side of rock pile")
    assert areas(view, "rock_c") == ("Top of rock pile", "Bottom of rock pile", "Left side of rock pile")
    assert areas(view, "brownlong1") == ("Bottom of rock pile", "On top of Victim", "Left side of rock pile")
    assert areas(view, "rock_d") == ("Top of rock pile", "On top of Brown rock", "Left side of rock pile")
    assert areas(view, "rock_far") == ("Left side of field",)
    assert areas(view, "human") == ("Left side of field",)
    assert areas(view, "robot") == ("Above rock pile", "Top of rock pile", "On top of Large rock",
                                    "Right side of rock pile")
    assert areas(view, "victim") == ("Bottom of rock pile",)
    assert {"actor": "Human", "location": ["Left side of field"]} in view.facts
    assert [s.obj_id for s in view.find("small rock", "<Left> side of field")] == ["rock_far"]


def test_identical_rocks_are_one_fact():
    world = {f"r{x}": rock(x=x, y=10) for x in range(5, 8)}
    view = WorldReader().read(world)
    assert view.facts == [{"object": "Small rock", "location": ["Top of rock pile", "Bottom of rock pile",
                                                                "Left side of rock pile"]}]
    assert len(view.seen) == 3


def test_the_tables_are_the_users_to_extend():
    reader = WorldReader(objects={**STUDY_OBJECTS, "Tree": lambda o: o.get("tree") is True},
                         pile=RockPile(left=0, right=3, floor=4, split=1, victim=frozenset()))
    view = reader.read({"t": {"name": "oak", "location": (3, 4), "tree": True}})
    assert view.facts == [{"object": "Tree", "location": ["Top of rock pile", "Bottom of rock pile",
                                                          "Right side of rock pile"]}]


def test_study_distance_counts_the_rocks_left_in_the_pile():
    assert study_distance(WORLD) == 6  # large, a, b, c, d and the part (not the far or the carried rock)


def test_the_editor_message_has_the_editors_shape():
    msg = editor_message(
        "Mine",
        situation=[[("object", "Large rock"), ("location", "Top of rock pile")]],
        human=[[("task", "Stand still in <location>"), ("location", "<Left> side of field")]],
        robot=[[("task", "Pick up <object> in <location>"), ("object", "Large rock")], []],
        end=[[("location", "On top of <Object>"), ("object", "Small rock")]],
    )
    assert set(msg) == {"name", "situation", "actionA", "actionB", "postsitu", "html_content"}
    assert is_editor_message(msg) and not is_editor_message({"cp_name": "x"}) and not is_editor_message("text")
    assert len(msg["actionA"]) == len(msg["actionB"]) == 2 and msg["actionA"][1] == ""
    assert msg["situation"][0] == (
        '<div class="item object_cp" clonable="false"><p>Large rock</p></div>'
        '<div class="item location" clonable="false"><p>Top of rock pile</p></div>'
    )
    assert '<button class="leftrightbutton"><i>Left</i></button><p> side of field</p>' in msg["actionA"][0]
    assert '<p>Pick up </p><div class="invulvakje"><i>object</i></div><p> in </p>' in msg["actionB"][0]
    assert '<p>On top of </p><button class="variablebutton"><i>Object</i></button>' in msg["postsitu"][0]
    assert json.loads(msg["html_content"])["postsitu"] == msg["postsitu"][0]
    with pytest.raises(ValueError):
        editor_message("bad", situation=[[("colour", "red")]])


def pattern(steps):
    return Pattern.from_json({"id": "p", "name": "P", "status": "active", "situation": [], "end_conditions": [],
                              "steps": steps})


def test_a_cp_run_steps_through_human_and_robot_actions():
    pick = {"action": "Pick up <object> in <location>", "object": "Small rock"}
    still = {"action": "Stand still in <location>", "location": "<Left> side of field"}
    run = CpRun(pattern([{"human": None, "robot": None}, {"human": still, "robot": pick},
                         {"human": None, "robot": pick}]), AgentState(1, "equal", False), 1)
    assert run.index == 1  # an empty row is no step
    assert run.robot_action.object == "Small rock" and run.human_action.location == "<Left> side of field"
    run.robot_did()
    assert run.index == 1 and run.robot_action is None  # waits for the human
    run.human_did()
    assert run.index == 2 and run.human_action is None
    run.robot_did()
    assert run.finished and run.step is None and run.robot_action is None


def test_the_study_reward():
    r = StudyReward()
    r.start(40)
    r.tick(38, idle=True)
    r.tick(35, victim_hits=1)
    assert r.value() == 5 - 1 - 15
    assert r.value(success=True) == 5 - 1 - 15 + 10
    assert r.value(success=False) == 5 - 1 - 15 - 50
    assert StudyReward(harm_weight=0).value() == 0


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_a_memory_without_cpmem_never_raises_backs_off_and_logs_once(caplog):
    clock = Clock()
    memory = RobotMemory("http://127.0.0.1:9", "cpmem_x", participant=1, round=1, clock=clock,
                         backoff=(0.5, 4.0))
    with caplog.at_level(logging.WARNING, logger="cpmem_client.matrx"):
        assert memory.initialize() is False
        ticks = [memory.tick(WORLD, AgentState(1, "equal", False), self_id="robot") for _ in range(5)]
        clock.now += 0.6
        memory.tick(WORLD, self_id="robot")  # retried after the first pause, fails again
        assert memory.handle_message(editor_message("x", [[("object", "Small rock")]])) is None
        assert memory.reward(1.0, cp="x", state=AgentState(1, "equal", False)) is None
        assert memory.finish(time_elapsed=1, remaining_rocks=0, victim_harm=0, success=True) is None
    assert all(t.result is None and t.running is None for t in ticks)
    assert ticks[0].view.facts, "the world is still read without memory"
    assert memory.failures == 2 and memory._pause == 1.0  # the second failure doubled the pause
    assert len([r for r in caplog.records if "without memory" in r.message]) == 1
    assert memory._pending_cps, "the participant's CP waits for cpmem"


def test_a_silent_cpmem_costs_a_tick_at_most_its_timeout():
    with socket.socket() as silent:  # accepts connections, never answers
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)
        port = silent.getsockname()[1]
        clock = Clock()
        memory = RobotMemory(f"http://127.0.0.1:{port}", "cpmem_x", participant=1, round=1,
                             tick_timeout=0.05, call_timeout=0.05, clock=clock)
        assert memory.initialize() is False
        assert memory.failures == 1 and not memory.online
        clock.now += 10
        assert memory.tick(WORLD, self_id="robot").result is None
        assert memory.failures == 2
        memory.close()


def test_a_failing_table_does_not_raise_into_the_loop(caplog):
    def broken(obj):
        raise KeyError("size")

    memory = RobotMemory("http://127.0.0.1:9", "cpmem_x", participant=1, round=1,
                         reader=WorldReader(objects={"Small rock": broken}))
    with caplog.at_level(logging.ERROR, logger="cpmem_client.matrx"):
        ticks = [memory.tick(WORLD, self_id="robot") for _ in range(3)]
    assert all(t.result is None and t.view.facts == [] for t in ticks)
    assert len([r for r in caplog.records if "a tick failed" in r.message]) == 1
