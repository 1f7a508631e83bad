"""Values the client refuses before sending, and the tick answer's decoding: no server."""

from __future__ import annotations

import math

import pytest

from cpmem_client import (
    AgentState,
    Client,
    CpmemError,
    DecisionScore,
    Fact,
    MatchResult,
    UnknownTerm,
    ValidationError,
)

NOWHERE = "http://127.0.0.1:9"


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Fact(location=9), "location"),
        (lambda: Fact(location=["Top of rock pile", 3]), "location[1]"),
        (lambda: Fact(object=5), "object"),
        (lambda: Fact(actor=b"Human"), "actor"),
        (lambda: AgentState(5, "human", False), "state.progress_quartile"),
        (lambda: AgentState(True, "human", False), "state.progress_quartile"),
        (lambda: AgentState(1, "nobody", False), "state.contributed_more"),
        (lambda: AgentState(1, "human", "no"), "state.human_standing_still"),
    ],
)
def test_bad_values_are_validation_errors_that_are_cpmem_errors(make, field):
    with pytest.raises(ValidationError) as e:
        make()
    assert isinstance(e.value, CpmemError)
    assert e.value.field == field and e.value.status is None


@pytest.mark.parametrize("reward", [math.nan, math.inf, -math.inf, "1.0", None, True])
def test_a_bad_reward_is_refused_before_sending(reward):
    # The port has no server: a refusal before sending is the only way to get a
    # ValidationError here (sending would be a TransportError).
    with Client(NOWHERE, "cpmem_x", timeout=0.2) as c:
        with pytest.raises(ValidationError) as e:
            c.report_reward("e", "cp", AgentState(1, "human", False), reward)
    assert e.value.field == "reward"


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"executing_cp": 1.5}, "executing_cp"),
        ({"executing_cp": True}, "executing_cp"),
        ({"executing_cp": "  "}, "executing_cp"),
        ({"scope": "team"}, "scope"),
        ({"include": ["body"]}, "include[0]"),
        ({"limit": 0}, "limit"),
    ],
)
def test_bad_match_arguments_are_refused_before_sending(kwargs, field):
    with Client(NOWHERE, "cpmem_x", timeout=0.2) as c:
        with pytest.raises(ValidationError) as e:
            c.match([Fact(object="Small rock")], "episode", **kwargs)
    assert e.value.field == field


def test_facts_that_are_not_json_are_validation_errors():
    with Client(NOWHERE, "cpmem_x", timeout=0.2) as c:
        with pytest.raises(ValidationError) as not_a_fact:
            c.match([42])
        assert not_a_fact.value.field == "facts[0]"
        with pytest.raises(ValidationError) as not_json:
            c.match([{"object": object()}])
        assert not_json.value.field == "body"
        with pytest.raises(ValidationError):
            c.match([Fact(object="Small rock")], state=AgentState(1, "human", False))


def test_a_compact_tick_answer_decodes_every_part():
    raw = {
        "matches": [
            {"id": "a", "cp_num": 90, "name": "Clear", "score": 1e9, "source": "preload", "end_conditions_hold": False},
            {"id": "b", "cp_num": None, "name": "Mine", "score": 2.0, "source": "own", "end_conditions_hold": True,
             "conditions": [{"condition": {"object": "Small rock"}, "fact": 0}]},
        ],
        "total": 2,
        "index_seq": 812,
        "scope": "memory",
        "unknown": [{"key": "object", "value": "large1"}],
        "near_misses": [{"cp_id": "c", "name": "Near", "conditions": []}],
        "decision": "start a",
        "decision_scores": [{"cp": "a", "n": 0, "mean": 0.0, "ucb": None}],
    }
    r = MatchResult.from_json(raw)
    assert [(m.id, m.cp_num, m.name, m.source, m.end_conditions_hold) for m in r.matches] == [
        ("a", 90, "Clear", "preload", False),
        ("b", None, "Mine", "own", True),
    ]
    assert r.matches[0].cp is None and r.matches[0].preloaded and not r.matches[1].preloaded
    assert r.matches[1].conditions == [{"condition": {"object": "Small rock"}, "fact": 0}]
    assert (r.total, r.index_seq, r.scope) == (2, 812, "memory")
    assert r.unknown == [UnknownTerm("object", "large1")]
    assert r.near_misses[0].cp_id == "c"
    assert r.start_cp == "a" and not r.stop
    assert r.decision_scores == [DecisionScore("a", 0, 0.0, None)]

    stop = MatchResult.from_json({"matches": [], "total": 0, "decision": "stop", "stop_reason": "deleted"})
    assert stop.stop and stop.stop_reason == "deleted" and stop.start_cp is None and stop.unknown == []


def test_a_match_with_its_body_decodes_the_body():
    body = {"id": "a", "name": "Clear", "status": "active", "situation": [{"object": "Small rock"}],
            "end_conditions": [], "steps": [{"human": None, "robot": {"action": "Pick up <object> in <location>",
                                                                       "object": "Small rock"}}]}
    r = MatchResult.from_json({"matches": [{"id": "a", "cp_num": 1, "name": "Clear", "score": 1.0,
                                            "source": "other", "end_conditions_hold": False, "cp": body}],
                               "total": 1})
    assert r.matches[0].cp.steps[0].robot.object == "Small rock"
