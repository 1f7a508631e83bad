"""The robot on cpmem_client.matrx in a MATRX 2.3.3 world of our own, headless, against a
live cpmem with the study's CPs imported: the world runs once (1,200 ticks) and each
test checks one thing the robot's life must show, on what the world recorded and on
cpmem's API afterwards."""

from __future__ import annotations

import secrets
from pathlib import Path
from types import SimpleNamespace

import pytest

from cpmem_client import AgentState, ConflictError
from cpmem_client.matrx import RobotMemory

TICKS = 1200
SEND_CP_AT = 300
PINNED_NAME = "Clear the top of the pile (MATRX test)"
OWN_NAME = "Large rock to the right (MATRX test)"
STUDY_FILE = Path(__file__).resolve().parents[3] / "shared" / "data" / "co-learning" / "raw-data.json"

# In cpmem's model: while a small rock lies on top of the pile, the robot takes one to
# the right of the field; it is over once the participant is on the left of the field.
PINNED = {
    "name": PINNED_NAME,
    "situation": [{"object": "Small rock", "location": "Top of rock pile"}],
    "end_conditions": [{"actor": "Human", "location": "Left side of field"}],
    "steps": [
        {"human": None, "robot": {"action": "Pick up <object> in <location>", "object": "Small rock",
                                  "location": "Top of rock pile"}},
        {"human": None, "robot": {"action": "Drop <object> in <location>", "object": "Small rock",
                                  "location": "Right side of field"}},
    ],
}


@pytest.fixture(scope="module")
def played(server):
    import usar

    admin = server["admin"]
    imported = admin.post("/v1/import", content=STUDY_FILE.read_bytes(), headers={"content-type": "application/json"})
    assert imported.status_code in (200, 201), imported.text
    created = admin.post("/v1/cps", json=PINNED)
    assert created.status_code == 201, created.text
    pinned_id = created.json()["id"]
    assert admin.put("/v1/preload", json={"cps": [pinned_id]}).status_code == 200

    participant = "matrx-" + secrets.token_hex(4)
    memory = RobotMemory(server["base"], server["robot_key"], participant=participant, round=1,
                         condition="memory", tick_timeout=2.0, call_timeout=5.0)
    record = usar.Record()
    builder = usar.build_world(memory, record, TICKS, usar.the_participants_cp(OWN_NAME), SEND_CP_AT)
    usar.run(builder)
    yield SimpleNamespace(record=record, memory=memory, pinned_id=pinned_id, admin=admin)
    admin.put("/v1/preload", json={"cps": []})
    memory.close()


def at(record, tick):
    return record.ticks[tick - 1]


def has_fact(facts, key, word, area):
    return any(f.get(key) == word and area in f["location"] for f in facts)


def test_the_world_ran_1000_ticks_and_cpmem_answered_every_one(played):
    r, m = played.record, played.memory
    assert len(r.ticks) >= 1000
    assert m.failures == 0 and all(t["answered"] for t in r.ticks[:-1])


def test_the_pinned_cp_is_preloaded(played):
    r, m = played.record, played.memory
    assert r.preload == [PINNED_NAME] and r.preload_source == "pin"
    body = m.client.known_cp(played.pinned_id)
    assert body is not None and [s.robot.action for s in body.steps] == [
        "Pick up <object> in <location>", "Drop <object> in <location>"]


def test_a_cp_starts_when_it_holds(played):
    r = played.record
    assert r.starts, "no CP ever started"
    first_tick, first = r.starts[0]
    assert first == PINNED_NAME and first_tick <= 10  # once the participant has left the field's left
    for tick, name in r.starts:
        t = at(r, tick)
        assert name in [n for _, n, _ in t["matches"]], f"{name} started at tick {tick} without holding"
        assert t["decision"].startswith("start ")
    held = at(r, first_tick)["facts"]
    assert has_fact(held, "object", "Small rock", "Top of rock pile")


def test_its_steps_run(played):
    r = played.record
    done = [what for _, name, what in r.actions if name == PINNED_NAME]
    assert "picked up" in done and "DropObject" in done and "dropped" in done
    assert done.index("picked up") < done.index("DropObject") < done.index("dropped")
    finished = [i for _, name, i in r.steps_done if name == PINNED_NAME]
    assert 2 in finished, "the pinned CP never got through both steps"
    assert has_fact(r.ticks[-1]["facts"], "object", "Small rock", "Right side of field")


def test_it_stops_by_the_study_rule(played):
    r = played.record
    reasons = {reason for _, _, reason in r.stops}
    assert reasons <= {"end_conditions_hold", "start_conditions_no_longer_hold", "disabled", "deleted"}
    ends = [(tick, name) for tick, name, reason in r.stops if reason == "end_conditions_hold"]
    gone = [(tick, name) for tick, name, reason in r.stops if reason == "start_conditions_no_longer_hold"]
    assert ends and gone, f"stops seen: {r.stops}"
    for tick, name in ends:
        if name == PINNED_NAME:  # its end: the participant is on the left of the field
            assert has_fact(at(r, tick)["facts"], "actor", "Human", "Left side of field")
    for tick, name in gone:
        if name == OWN_NAME:  # its start: the large rock on top of the pile
            assert not has_fact(at(r, tick)["facts"], "object", "Large rock", "Top of rock pile")
    for tick, name in ends + gone:
        assert at(r, tick)["decision"] == "stop"
        assert at(r, tick - 1)["running"] == name


def test_the_participants_cp_matches_on_the_next_tick(played):
    r = played.record
    assert r.sent_cp == (SEND_CP_AT, OWN_NAME)
    stored = [(tick, cp_id) for tick, cp_id in r.stored if cp_id is not None]
    assert len(stored) == 1
    tick, cp_id = stored[0]
    assert tick == SEND_CP_AT + 1
    assert (cp_id, OWN_NAME, "own") in at(r, tick)["matches"]
    body = played.memory.client.known_cp(cp_id)
    assert body.end_conditions, "the editor's end situation became end conditions"
    assert [s.robot.object for s in body.steps if s.robot] == ["Large rock", "Large rock"]
    assert [s.human.location for s in body.steps if s.human] == ["<Left> side of field"]


def test_the_robot_matches_only_its_memory(played):
    sources = {src for t in played.record.ticks for _, _, src in t["matches"]}
    assert sources <= {"preload", "own"}, sources


def test_rewards_arrive_and_read_back(played):
    r, m = played.record, played.memory
    assert r.rewards and all(answer is not None for _, _, _, answer in r.rewards)
    pinned = [(state, answer) for _, name, state, answer in r.rewards if name == PINNED_NAME]
    assert pinned, "the pinned CP was never rewarded"
    state, last = pinned[-1]
    sent = sum(1 for s, _ in pinned if s == state)
    assert last["n"] >= sent
    back = m.client.match([{"object": "Small rock", "location": ["Top of rock pile"]}], m.episode.id,
                          state=AgentState(**state))
    scores = {s.cp: s for s in back.decision_scores}
    assert scores[played.pinned_id].n == last["n"] and scores[played.pinned_id].mean == pytest.approx(last["mean"])


def test_the_outcome_arrives(played):
    r, m = played.record, played.memory
    assert r.outcome is not None and m.finished
    own = [cp_id for _, cp_id in r.stored if cp_id][0]
    outcome = played.admin.get(f"/v1/cps/{own}").json()["outcome"]
    assert {k: outcome[k] for k in r.final} == r.final
    with pytest.raises(ConflictError):
        m.client.report_outcome(m.episode.id, time_elapsed=1, remaining_rocks=0, victim_harm=0, success=True)


def test_without_cpmem_the_world_runs_on_and_the_outage_is_logged_once(server, caplog):
    import logging
    import socket

    import usar

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        dead = s.getsockname()[1]
    memory = RobotMemory(f"http://127.0.0.1:{dead}", server["robot_key"], participant="nobody", round=1)
    record = usar.Record()
    with caplog.at_level(logging.WARNING, logger="cpmem_client.matrx"):
        usar.run(usar.build_world(memory, record, 300, usar.the_participants_cp("Never stored"), 50))
    assert len(record.ticks) >= 299 and not any(t["answered"] for t in record.ticks)
    assert record.starts == [] and record.outcome is None and record.sent_cp == (50, "Never stored")
    assert len([r for r in caplog.records if "without memory" in r.message]) == 1
    assert memory._pending_cps, "the participant's CP waits for cpmem's return"
