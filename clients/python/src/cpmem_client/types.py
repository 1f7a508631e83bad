"""Typed views of cpmem's JSON. Each keeps the raw dict in `raw` for fields not
modelled here."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Union


@dataclass(frozen=True)
class Fact:
    """One thing the agent observes; `location` may list every area it is in."""

    object: Optional[str] = None
    location: Union[str, Sequence[str], None] = None
    actor: Optional[str] = None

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
    """The agent's small state that keys the reward statistics."""

    progress_quartile: int
    contributed_more: str  # "human", "robot" or "equal"
    human_standing_still: bool

    def to_json(self) -> Dict[str, Any]:
        return {
            "progress_quartile": self.progress_quartile,
            "contributed_more": self.contributed_more,
            "human_standing_still": self.human_standing_still,
        }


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
            preload_source=d.get("selection", {}).get("source", "none"),
            raw=d,
        )


@dataclass(frozen=True)
class Match:
    cp: Pattern
    score: float
    preloaded: bool
    end_conditions_hold: bool
    conditions: Optional[List[Dict[str, Any]]] = None


@dataclass(frozen=True)
class MatchResult:
    """The CPs that hold, best first, and (with a state) what to do."""

    matches: List[Match]
    total: int
    decision: Optional[str] = None
    raw: Dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def start_cp(self) -> Optional[str]:
        """The CP id the decision says to start, if it says `start <id>`."""
        if self.decision and self.decision.startswith("start "):
            return self.decision[len("start "):]
        return None

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "MatchResult":
        return cls(
            matches=[
                Match(
                    cp=Pattern.from_json(m["cp"]),
                    score=m["score"],
                    preloaded=m["preloaded"],
                    end_conditions_hold=m["end_conditions_hold"],
                    conditions=m.get("conditions"),
                )
                for m in d["matches"]
            ],
            total=d["total"],
            decision=d.get("decision"),
            raw=d,
        )
