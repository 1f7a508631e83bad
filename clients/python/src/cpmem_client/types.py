"""Typed views of cpmem's JSON. Each keeps the raw dict in `raw` for fields not
modelled here.

The tick answer (`MatchResult`) is decoded on every tick inside MATRX's loop, so its
parts are slotted classes and named tuples built straight from the decoded JSON: no
dataclass machinery, no copies, and a CP body only when the caller asked for it."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Union

from .errors import ValidationError

CONTRIBUTORS = ("human", "robot", "equal")


def _text_or_none(value: Any, name: str) -> None:
    if value is not None and not isinstance(value, str):
        raise ValidationError.refused(name, f"must be text, got {type(value).__name__}")


@dataclass(frozen=True)
class Fact:
    """One thing the agent observes; `location` may list every area it is in.
    Values are checked here, so a bad one fails in the agent's code with a
    `ValidationError` rather than as a 422 (or a crash) later."""

    object: Optional[str] = None
    location: Union[str, Sequence[str], None] = None
    actor: Optional[str] = None

    def __post_init__(self) -> None:
        _text_or_none(self.object, "object")
        _text_or_none(self.actor, "actor")
        loc = self.location
        if loc is None or isinstance(loc, str):
            return
        if not isinstance(loc, (list, tuple)):
            raise ValidationError.refused("location", f"must be text or a list of text, got {type(loc).__name__}")
        for i, area in enumerate(loc):
            if not isinstance(area, str):
                raise ValidationError.refused(f"location[{i}]", f"must be text, got {type(area).__name__}")
        object.__setattr__(self, "location", tuple(loc))

    def to_json(self) -> Dict[str, Any]:
        out: Dict[str, Any] = {}
        if self.object is not None:
            out["object"] = self.object
        if self.location is not None:
            out["location"] = self.location if isinstance(self.location, str) else list(self.location)
        if self.actor is not None:
            out["actor"] = self.actor
        return out


@dataclass(frozen=True)
class AgentState:
    """The agent's small state that keys the reward statistics (the study's 24 cells)."""

    progress_quartile: int  # 1..4
    contributed_more: str  # "human", "robot" or "equal"
    human_standing_still: bool

    def __post_init__(self) -> None:
        q = self.progress_quartile
        if isinstance(q, bool) or not isinstance(q, int) or not 1 <= q <= 4:
            raise ValidationError.refused("state.progress_quartile", f"must be an integer 1..4, got {q!r}")
        if self.contributed_more not in CONTRIBUTORS:
            raise ValidationError.refused(
                "state.contributed_more", f"must be one of {', '.join(CONTRIBUTORS)}, got {self.contributed_more!r}"
            )
        if not isinstance(self.human_standing_still, bool):
            raise ValidationError.refused("state.human_standing_still", "must be true or false")

    def to_json(self) -> Dict[str, Any]:
        return {
            "progress_quartile": self.progress_quartile,
            "contributed_more": self.contributed_more,
            "human_standing_still": self.human_standing_still,
        }


def check_reward(reward: Any) -> float:
    """A reward is a finite number; NaN or infinity would poison the CP's mean."""
    if isinstance(reward, bool) or not isinstance(reward, (int, float)):
        raise ValidationError.refused("reward", f"must be a number, got {type(reward).__name__}")
    if not math.isfinite(reward):
        raise ValidationError.refused("reward", f"must be finite, got {reward!r}")
    return float(reward)


CpRef = Union[str, int]


def check_cp_ref(cp: Any, name: str) -> CpRef:
    """A CP is named by its id, its cp_num or its name in the episode's memory."""
    if isinstance(cp, bool) or not isinstance(cp, (str, int)):
        raise ValidationError.refused(name, f"must be a CP id, cp_num or name, got {type(cp).__name__}")
    if isinstance(cp, str) and not cp.strip():
        raise ValidationError.refused(name, "must not be blank")
    if isinstance(cp, int) and cp < 0:
        raise ValidationError.refused(name, "a cp_num is never negative")
    return cp


@dataclass(frozen=True)
class Condition:
    object: Optional[str] = None
    location: Optional[str] = None
    actor: Optional[str] = None

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "Condition":
        return cls(d.get("object"), d.get("location"), d.get("actor"))


@dataclass(frozen=True)
class Action:
    action: Optional[str] = None
    object: Optional[str] = None
    location: Optional[str] = None
    actor: Optional[str] = None

    @classmethod
    def from_json(cls, d: Optional[Dict[str, Any]]) -> Optional["Action"]:
        if d is None:
            return None
        return cls(d.get("action"), d.get("object"), d.get("location"), d.get("actor"))


@dataclass(frozen=True)
class Step:
    human: Optional[Action]
    robot: Optional[Action]


@dataclass(frozen=True)
class Pattern:
    """A collaboration pattern: start conditions, optional end conditions, steps."""

    id: str
    name: str
    status: str
    situation: List[Condition]
    end_conditions: List[Condition]
    steps: List[Step]
    cp_num: Optional[int] = None
    participant: Optional[str] = None
    round: Optional[int] = None
    outcome: Optional[Dict[str, Any]] = None
    episode_id: Optional[str] = None
    raw: Dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "Pattern":
        return cls(
            id=d["id"],
            name=d["name"],
            status=d["status"],
            situation=[Condition.from_json(c) for c in d.get("situation", [])],
            end_conditions=[Condition.from_json(c) for c in d.get("end_conditions", [])],
            steps=[
                Step(Action.from_json(s.get("human")), Action.from_json(s.get("robot")))
                for s in d.get("steps", [])
            ],
            cp_num=d.get("cp_num"),
            participant=d.get("participant"),
            round=d.get("round"),
            outcome=d.get("outcome"),
            episode_id=d.get("episode_id"),
            raw=d,
        )


@dataclass(frozen=True)
class Episode:
    id: str
    participant: str
    round: int
    condition: Optional[str]
    preload: List[Pattern]
    preload_source: str
    raw: Dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "Episode":
        return cls(
            id=d["id"],
            participant=d["participant"],
            round=d["round"],
            condition=d.get("condition"),
            preload=[Pattern.from_json(p) for p in d.get("preload", [])],
            preload_source=(d.get("selection") or {}).get("source", "none"),
            raw=d,
        )


class Match:
    """One CP that holds. `cp` is its body only when the match asked for
    `include=["cp"]`; otherwise `Client.get_cp(match.id)` has it (cached)."""

    __slots__ = ("id", "cp_num", "name", "score", "source", "end_conditions_hold", "cp", "conditions")

    def __init__(
        self,
        id: str,
        cp_num: Optional[int],
        name: str,
        score: float,
        source: str,
        end_conditions_hold: bool,
        cp: Optional[Pattern] = None,
        conditions: Optional[List[Dict[str, Any]]] = None,
    ):
        self.id = id
        self.cp_num = cp_num
        self.name = name
        self.score = score
        self.source = source  # "preload", "own" or "other"
        self.end_conditions_hold = end_conditions_hold
        self.cp = cp
        self.conditions = conditions

    @property
    def preloaded(self) -> bool:
        return self.source == "preload"

    def __repr__(self) -> str:
        return f"Match(id={self.id!r}, cp_num={self.cp_num!r}, name={self.name!r}, score={self.score!r}, source={self.source!r})"


class UnknownTerm(NamedTuple):
    """A fact term that no active CP uses: usually a mistranslated world."""

    key: str  # "object", "actor" or "location"
    value: str


class NearMiss(NamedTuple):
    cp_id: str
    name: str
    conditions: List[Dict[str, Any]]


class DecisionScore(NamedTuple):
    cp: str
    n: int
    mean: float
    ucb: Optional[float]


def _match(m: Dict[str, Any]) -> Match:
    body = m.get("cp")
    return Match(
        m["id"],
        m.get("cp_num"),
        m["name"],
        m["score"],
        m["source"],
        m["end_conditions_hold"],
        Pattern.from_json(body) if body is not None else None,
        m.get("conditions"),
    )


class MatchResult:
    """The CPs that hold, best first, and (with `state` or `executing_cp`) what to do."""

    __slots__ = (
        "matches",
        "total",
        "index_seq",
        "scope",
        "unknown",
        "near_misses",
        "decision",
        "stop_reason",
        "decision_scores",
        "raw",
    )

    def __init__(
        self,
        matches: List[Match],
        total: int,
        index_seq: Optional[int] = None,
        scope: Optional[str] = None,
        unknown: Sequence[UnknownTerm] = (),
        near_misses: Optional[List[NearMiss]] = None,
        decision: Optional[str] = None,
        stop_reason: Optional[str] = None,
        decision_scores: Optional[List[DecisionScore]] = None,
        raw: Optional[Dict[str, Any]] = None,
    ):
        self.matches = matches
        self.total = total
        self.index_seq = index_seq
        self.scope = scope
        self.unknown = list(unknown)
        self.near_misses = near_misses
        self.decision = decision
        self.stop_reason = stop_reason
        self.decision_scores = decision_scores
        self.raw = raw if raw is not None else {}

    @property
    def start_cp(self) -> Optional[str]:
        """The CP id the decision says to start, if it says `start <id>`."""
        d = self.decision
        if d is not None and d.startswith("start "):
            return d[6:]
        return None

    @property
    def stop(self) -> bool:
        return self.decision == "stop"

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "MatchResult":
        near = d.get("near_misses")
        scores = d.get("decision_scores")
        return cls(
            matches=[_match(m) for m in d["matches"]],
            total=d["total"],
            index_seq=d.get("index_seq"),
            scope=d.get("scope"),
            unknown=[UnknownTerm(u["key"], u["value"]) for u in d.get("unknown", ())],
            near_misses=None
            if near is None
            else [NearMiss(n.get("cp_id"), n.get("name"), n.get("conditions", [])) for n in near],
            decision=d.get("decision"),
            stop_reason=d.get("stop_reason"),
            decision_scores=None
            if scores is None
            else [DecisionScore(s["cp"], s["n"], s["mean"], s.get("ucb")) for s in scores],
            raw=d,
        )

    def __repr__(self) -> str:
        return (
            f"MatchResult(total={self.total}, decision={self.decision!r}, stop_reason={self.stop_reason!r}, "
            f"matches={self.matches!r}, unknown={self.unknown!r})"
        )

