"""The client against a live cpmem with the study's 209 CPs."""

from __future__ import annotations

import uuid

import pytest

from cpmem_client import (
    AgentState,
    AuthError,
    Client,
    ConflictError,
    Fact,
    NotFoundError,
    TransportError,
    UnknownTerm,
    ValidationError,
)
from cpmem_client.matrx import editor_message

from conftest import wait_until

ROCK_ON_PILE = [Fact(object="Large rock", location=["Top of rock pile", "Rock pile"])]


def test_open_episode_preloads_the_pinned_cp(server, client):
    admin = server["admin"]
    cp = admin.get("/v1/cps", params={"cp_num": 40}).json()["items"][0]
    pinned = admin.put("/v1/preload", json={"cps": [cp["id"]]})
    assert pinned.status_code == 200
    try:
        episode = client.open_episode(4081, 2, condition="memory")
        assert episode.preload_source == "pin"
        assert [p.id for p in episode.preload] == [cp["id"]]
        assert episode.preload[0].situation[0].location == "On top of Small rock"
        assert client.known_cp(cp["id"]) is episode.preload[0], "the client keeps the preload's bodies"
        assert client.get_cp(cp["id"]) is episode.preload[0]
        assert client.open_episode("4081", 3, condition="control").preload == []
    finally:
        admin.put("/v1/preload", json={"cps": []})


def test_match_returns_typed_cps_best_first(client):
    wait_until(lambda: client.match(ROCK_ON_PILE).total, "the study CPs are indexed")
    compact = client.match(ROCK_ON_PILE, limit=1000)
    assert all(m.cp is None and m.source == "other" for m in compact.matches), "bodies only on request"
    result = client.match(ROCK_ON_PILE, limit=1000, include=["cp"])
    assert [m.id for m in result.matches] == [m.id for m in compact.matches]
    assert result.total == len(result.matches) > 0
    for m in result.matches:
        assert m.cp.id == m.id and m.cp.name == m.name and client.known_cp(m.id) is m.cp
        for c in m.cp.situation:  # the one fact satisfies every condition
            assert c.object in (None, "Large rock") and c.actor is None
            assert c.location in (None, "Top of rock pile", "Rock pile")
        assert m.cp.steps, "a CP comes with its steps"
    scores = [m.score for m in result.matches]
    assert scores == sorted(scores, reverse=True)
    # Dict facts work too, and brackets/case do not matter.
    same = client.match([{"object": "LARGE rock", "location": "<Top> of rock pile"}], limit=1000)
    assert {m.id for m in same.matches} == {m.id for m in result.matches}


def test_episode_match_decides_and_cp_and_outcome_round_trip(client):
    episode = client.open_episode(4099, 1, condition="memory")
    state = AgentState(progress_quartile=1, contributed_more="human", human_standing_still=True)
    wait_until(lambda: client.match(ROCK_ON_PILE).total, "the study CPs are indexed")
    result = client.match(ROCK_ON_PILE, episode.id, state=state)
    assert result.start_cp in {m.id for m in result.matches}
    stats = client.report_reward(episode.id, result.start_cp, state, 1.0)
    assert stats["n"] == 1

    boxes = {
        "cp_name": "Clear the pile together",
        "situation": [[{"type": "object", "content": "Small rock"},
                       {"type": "location", "content": "Top of rock pile"}]],
        "HumanAction": [[{"type": "action", "content": "Stand still in <location>"},
                         {"type": "location", "content": "<Left> side of field"}]],
        "RobotAction": [[{"type": "action", "content": "Pick up <object> in <location>"},
                         {"type": "object", "content": "Small rock"}]],
    }
    cp = client.add_cp(episode.id, boxes)
    assert (cp.participant, cp.round) == ("4099", 1)
    assert cp.steps[0].human.location == "<Left> side of field"
    outcome = client.report_outcome(episode.id, time_elapsed=2100, remaining_rocks=3,
                                    victim_harm=200, success=False)
    assert outcome["outcome"]["remaining_rocks"] == 3
    with pytest.raises(ConflictError):
        client.report_outcome(episode.id, time_elapsed=1, remaining_rocks=0, victim_harm=0, success=True)
    small = [Fact(object="small rock", location="top of rock pile")]
    wait_until(lambda: any(m.id == cp.id for m in client.match(small, limit=1000).matches),
               "the new CP is indexed")


def test_errors_become_exceptions(server, client):
    with pytest.raises(ValidationError) as bad:
        client.match([{"colour": "red"}])
    assert bad.value.status == 422 and bad.value.field.startswith("facts[0]")
    with pytest.raises(ValidationError) as empty:
        client.match([Fact(object="   ")])
    assert empty.value.field == "facts[0].object"
    with pytest.raises(NotFoundError):
        client.match(ROCK_ON_PILE, "00000000-0000-0000-0000-000000000000")
    with pytest.raises(ValidationError):
        client.match(ROCK_ON_PILE, state=AgentState(1, "human", False))
    with Client(server["base"], "cpmem_not-a-key") as stranger:
        with pytest.raises(AuthError):
            stranger.match(ROCK_ON_PILE)
    with Client("http://127.0.0.1:9", "cpmem_x", timeout=0.5) as nowhere:
        with pytest.raises(TransportError):
            nowhere.match(ROCK_ON_PILE)


def test_the_episode_memory_is_the_preload_and_its_own_cps(server, client):
    episode = client.open_episode("py-memory-" + uuid.uuid4().hex[:6], 1, condition="memory")
    small = [Fact(object="Small rock", location=["Top of rock pile"])]
    wait_until(lambda: client.match(small).total, "the study CPs are indexed")
    before = client.match(small, episode.id)
    assert before.scope == "memory" and before.matches == [], "other teams' CPs are not this robot's memory"
    everything = client.match(small, episode.id, scope="all", limit=1000)
    assert everything.scope == "all" and {m.source for m in everything.matches} == {"other"}

    mine = client.add_cp(episode.id, editor_message(
        "Small rock away (client test)",
        situation=[[("object", "Small rock"), ("location", "Top of rock pile")]],
        human=[[("task", "Stand still in <location>"), ("location", "<Left> side of field")]],
        robot=[[("task", "Pick up <object> in <location>"), ("object", "Small rock"),
                ("location", "Top of rock pile")]],
        end=[[("actor", "Human"), ("location", "<Right> side of field")]],
    ))
    assert mine.end_conditions and mine.steps[0].robot.object == "Small rock"
    assert client.known_cp(mine.id) is mine
    # Read-your-writes: the very next request matches it, as the episode's own CP.
    after = client.match(small, episode.id)
    assert [(m.id, m.source) for m in after.matches] == [(mine.id, "own")]

    state = AgentState(2, "equal", False)
    by_name = client.match(small, episode.id, executing_cp=mine.name)
    assert by_name.decision == "continue"
    ended = client.match(small + [Fact(actor="Human", location="Right side of field")], episode.id,
                         executing_cp=mine.id)
    assert (ended.decision, ended.stop_reason) == ("stop", "end_conditions_hold")
    gone = client.match([Fact(object="Large rock", location="Top of rock pile")], episode.id,
                        executing_cp=mine.name)
    assert (gone.decision, gone.stop_reason) == ("stop", "start_conditions_no_longer_hold")
    assert client.report_reward(episode.id, mine.name, state, 2.0)["n"] == 1
    assert client.report_reward(episode.id, mine.id, state, 4.0)["mean"] == 3.0
    scores = client.match(small, episode.id, state=state).decision_scores
    assert [(s.cp, s.n, s.mean) for s in scores] == [(mine.id, 2, 3.0)]


def test_robots_read_cps_by_id_and_a_disabled_one_is_gone(server, client):
    admin = server["admin"]
    cp = admin.get("/v1/cps", params={"cp_num": 41}).json()["items"][0]
    fetched = client.get_cp(cp["id"])
    assert fetched.cp_num == 41 and client.known_cp(41) is fetched and client.known_cp(fetched.name) is fetched
    assert admin.post(f"/v1/cps/{cp['id']}/disable", json={"reason": "client test"}).status_code == 200
    try:
        with pytest.raises(NotFoundError):
            client.get_cp(cp["id"], refresh=True)
    finally:
        admin.post(f"/v1/cps/{cp['id']}/enable", json={"reason": "client test"})


def test_unknown_names_the_terms_no_cp_uses(client):
    wait_until(lambda: client.match(ROCK_ON_PILE).total, "the study CPs are indexed")
    # (a location-only CP, 166, holds wherever anything is: no location here)
    result = client.match([Fact(object="large1")])
    assert result.matches == [] and UnknownTerm("object", "large1") in result.unknown
