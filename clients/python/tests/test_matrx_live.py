"""cpmem_client.matrx's RobotMemory against a live cpmem, with plain-dict worlds instead
of MATRX (tests/matrx runs it inside a real MATRX world)."""

from __future__ import annotations

import uuid

from cpmem_client import AgentState
from cpmem_client.matrx import RobotMemory, editor_message

PINNED = {
    "name": "Small rock away (adapter test)",
    "situation": [{"object": "Small rock", "location": "Top of rock pile"}],
    "end_conditions": [{"actor": "Human", "location": "Left side of field"}],
    "steps": [{"human": None, "robot": {"action": "Pick up <object> in <location>", "object": "Small rock",
                                        "location": "Top of rock pile"}}],
}


def world(small_on_top=True, human_x=12, large_on_top=False):
    objs = {
        "robot": {"name": "Robot", "location": (16, 1), "isAgent": True, "class_inheritance": ["AgentBrain"]},
        "human": {"name": "Human", "location": (human_x, 1), "isAgent": True,
                  "class_inheritance": ["HumanAgentBrain", "AgentBrain"]},
    }
    if small_on_top:
        objs["rock"] = {"name": "rock1", "location": (6, 10), "is_movable": True}
    if large_on_top:
        objs["large1"] = {"name": "large1", "location": (12, 9), "is_movable": True, "large": True,
                          "class_inheritance": ["LargeObject", "EnvObject"]}
    return objs


def test_a_robots_life_on_cpmem(server):
    admin = server["admin"]
    pinned = admin.post("/v1/cps", json=PINNED).json()["id"]
    assert admin.put("/v1/preload", json={"cps": [pinned]}).status_code == 200
    memory = RobotMemory(server["base"], server["robot_key"], participant="adapter-" + uuid.uuid4().hex[:6],
                         round=1, condition="memory", tick_timeout=2.0, call_timeout=5.0)
    try:
        assert memory.initialize() and [p.id for p in memory.preload] == [pinned]
        state = AgentState(2, "equal", False)

        first = memory.tick(world(), state, self_id="robot")
        assert first.started is not None and first.started.cp.id == pinned
        assert first.running.robot_action.object == "Small rock"
        assert memory.tick(world(), self_id="robot").result.decision == "continue"

        ended = memory.tick(world(human_x=2), self_id="robot")  # the participant is on the left
        assert ended.stopped is not None and ended.stop_reason == "end_conditions_hold"
        assert memory.running is None
        assert memory.reward(3.0)["n"] == 1  # for the run that stopped, in the state it started in

        mine = memory.handle_message(editor_message(
            "Large rock away (adapter test)",
            situation=[[("object", "Large rock"), ("location", "Top of rock pile")]],
            robot=[[("task", "Pick up <object> in <location>"), ("object", "Large rock"),
                    ("location", "Top of rock pile")]],
        ))
        assert mine is not None and memory.cp(mine.name) is mine
        now = memory.tick(world(small_on_top=False, large_on_top=True), state, self_id="robot")
        assert [(m.id, m.source) for m in now.result.matches] == [(mine.id, "own")]
        assert now.started.cp.id == mine.id
        gone = memory.tick(world(small_on_top=False), self_id="robot")
        assert gone.stop_reason == "start_conditions_no_longer_hold"
        assert memory.reward(-1.0, cp=mine.name)["n"] == 1  # a CP named by its name

        assert memory.finish(time_elapsed=120, remaining_rocks=0, victim_harm=0, success=True) is not None
        assert memory.tick(world(), state, self_id="robot").result is None, "a finished round asks no more"
        assert admin.get(f"/v1/cps/{mine.id}").json()["outcome"]["success"] is True
        assert memory.failures == 0
    finally:
        admin.put("/v1/preload", json={"cps": []})
        memory.close()
