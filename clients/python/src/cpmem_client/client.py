"""A small synchronous client: MATRX's `decide_on_action` is synchronous, so is this.
One `httpx.Client` keeps the connection open between ticks.

The client remembers every CP body it has seen: the episode's preload, the CPs it wrote,
and any it fetched by id. A tick answer is compact (ids and names), so the agent looks
bodies up here and the network sees each body at most once."""

from __future__ import annotations

import json
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import httpx

from .errors import ApiError, RequestTimeout, TransportError, ValidationError, error_for
from .tickline import TickLine
from .types import AgentState, CpRef, Episode, Fact, MatchResult, Pattern, check_cp_ref, check_reward

FactLike = Union[Fact, Mapping[str, Any]]

SCOPES = ("memory", "all")
INCLUDES = ("cp",)

_JSON = {"content-type": "application/json"}


def _facts_json(facts: Iterable[FactLike]) -> List[Any]:
    out: List[Any] = []
    for i, f in enumerate(facts):
        if isinstance(f, Fact):
            out.append(f.to_json())
        elif isinstance(f, Mapping):
            out.append(f)
        else:
            raise ValidationError.refused(f"facts[{i}]", f"must be a Fact or a mapping, got {type(f).__name__}")
    return out


def _encode(body: Any) -> bytes:
    try:
        # allow_nan=False: NaN is not JSON, and the server would refuse it anyway.
        return json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
    except (TypeError, ValueError) as e:
        raise ValidationError.refused("body", f"cannot be sent as JSON: {e}") from None


def _decode(method: str, path: str, status: int, content: bytes) -> Any:
    if 200 <= status < 300:
        try:
            return json.loads(content)
        except ValueError as e:
            raise TransportError(f"{method} {path}: answer is not JSON") from e
    try:
        error = json.loads(content)["error"]
        problem = error_for(status, error["code"], error["message"], error.get("field"))
    except (ValueError, KeyError, TypeError):
        problem = ApiError(status, "unknown", content[:200].decode("utf-8", "replace"))
    raise problem


class Client:
    """`Client("http://127.0.0.1:8080", api_key="cpmem_...")`; a robot key suffices.
    `timeout` is the default per call in seconds; each call can pass its own."""

    def __init__(
        self,
        base_url: str,
        api_key: str,
        timeout: float = 2.0,
        transport: Optional[httpx.BaseTransport] = None,
    ):
        headers = {"Authorization": f"Bearer {api_key}"}
        self._http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers, timeout=timeout, transport=transport)
        self._timeout = timeout
        # The tick path (match) has a lighter connection of its own; a caller's httpx
        # transport takes every request, ticks included.
        self._tick = TickLine(base_url, headers) if transport is None else None
        self._bodies: Dict[str, Pattern] = {}

    def close(self) -> None:
        self._http.close()
        if self._tick is not None:
            self._tick.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _call(self, method: str, path: str, body: Any = None, timeout: Optional[float] = None) -> Any:
        content = _encode(body) if body is not None else None
        if method == "POST" and self._tick is not None and path.endswith("/match"):
            status, answer = self._tick.post(path, content, self._timeout if timeout is None else timeout)
            return _decode(method, path, status, answer)
        kwargs: Dict[str, Any] = {}
        if timeout is not None:
            kwargs["timeout"] = timeout
        try:
            response = self._http.request(
                method, path, content=content, headers=_JSON if content is not None else None, **kwargs
            )
        except httpx.TimeoutException as e:
            raise RequestTimeout(f"{method} {path}: no answer in time ({e.__class__.__name__})") from e
        except (httpx.HTTPError, httpx.InvalidURL, httpx.StreamError) as e:
            raise TransportError(f"{method} {path}: {e}") from e
        return _decode(method, path, response.status_code, response.content)

    def _remember(self, p: Pattern) -> Pattern:
        self._bodies[p.id] = p
        return p

    def open_episode(
        self,
        participant: Union[str, int],
        round: int,
        condition: Optional[str] = None,
        *,
        timeout: Optional[float] = None,
    ) -> Episode:
        """Opens an episode; `Episode.preload` is the memory to load in `initialize`
        (and the client keeps those bodies)."""
        body: Dict[str, Any] = {"participant": participant, "round": round}
        if condition is not None:
            body["condition"] = condition
        episode = Episode.from_json(self._call("POST", "/v1/episodes", body, timeout))
        for p in episode.preload:
            self._remember(p)
        return episode

    def match(
        self,
        facts: Iterable[FactLike],
        episode_id: Optional[str] = None,
        *,
        limit: Optional[int] = None,
        explain: bool = False,
        include: Sequence[str] = (),
        scope: Optional[str] = None,
        executing_cp: Optional[CpRef] = None,
        state: Optional[AgentState] = None,
        timeout: Optional[float] = None,
    ) -> MatchResult:
        """The CPs that hold for this tick's facts, best first, compactly (id, cp_num,
        name, score, source). `include=["cp"]` adds their bodies. Inside an episode the
        match runs over the episode's memory (`scope="all"`: every active CP), and
        `state`/`executing_cp` add a `decision` (with `stop_reason` when it says stop)."""
        body: Dict[str, Any] = {"facts": _facts_json(facts)}
        if limit is not None:
            if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
                raise ValidationError.refused("limit", f"must be a positive integer, got {limit!r}")
            body["limit"] = limit
        if explain:
            body["explain"] = True
        if include:
            include = list(include)
            for i, what in enumerate(include):
                if what not in INCLUDES:
                    raise ValidationError.refused(f"include[{i}]", f"must be one of {', '.join(INCLUDES)}")
            body["include"] = include
        if episode_id is None:
            if executing_cp is not None or state is not None or scope is not None:
                raise ValidationError.refused(
                    "episode_id", "executing_cp, state and scope need an episode (POST /v1/match matches all CPs)"
                )
            result = MatchResult.from_json(self._call("POST", "/v1/match", body, timeout))
        else:
            if scope is not None:
                if scope not in SCOPES:
                    raise ValidationError.refused("scope", f"must be one of {', '.join(SCOPES)}, got {scope!r}")
                body["scope"] = scope
            if executing_cp is not None:
                body["executing_cp"] = check_cp_ref(executing_cp, "executing_cp")
            if state is not None:
                if not isinstance(state, AgentState):
                    raise ValidationError.refused("state", "must be an AgentState")
                body["state"] = state.to_json()
            result = MatchResult.from_json(self._call("POST", f"/v1/episodes/{episode_id}/match", body, timeout))
        if include:
            for m in result.matches:
                if m.cp is not None:
                    self._remember(m.cp)
        return result

    def get_cp(self, cp_id: str, *, refresh: bool = False, timeout: Optional[float] = None) -> Pattern:
        """A CP's body by id: from the client's memory (preload, own writes, earlier
        fetches) or, the first time, GET /v1/cps/{id}."""
        if not isinstance(cp_id, str) or not cp_id:
            raise ValidationError.refused("id", "must be a CP id")
        if not refresh:
            known = self._bodies.get(cp_id)
            if known is not None:
                return known
        return self._remember(Pattern.from_json(self._call("GET", f"/v1/cps/{cp_id}", None, timeout)))

    def known_cp(self, cp: CpRef) -> Optional[Pattern]:
        """A body the client already has, by id, cp_num or name, without a request."""
        if isinstance(cp, str):
            known = self._bodies.get(cp)
            if known is not None:
                return known
        for p in self._bodies.values():
            if p.name == cp if isinstance(cp, str) else p.cp_num == cp:
                return p
        return None

    def report_reward(
        self,
        episode_id: str,
        cp: CpRef,
        state: AgentState,
        reward: float,
        *,
        timeout: Optional[float] = None,
    ) -> Dict[str, Any]:
        """Adds `reward` to the CP's statistics in `state`'s cell; the CP may be named
        by id, cp_num or its name in the episode's memory."""
        if not isinstance(state, AgentState):
            raise ValidationError.refused("state", "must be an AgentState")
        body = {"cp": check_cp_ref(cp, "cp"), "state": state.to_json(), "reward": check_reward(reward)}
        return self._call("POST", f"/v1/episodes/{episode_id}/reward", body, timeout)

    def add_cp(self, episode_id: str, cp: Mapping[str, Any], *, timeout: Optional[float] = None) -> Pattern:
        """Stores a CP the human defined, in any shape the server takes: cpmem's model,
        the study's box format (`cp_name`, `situation`, `HumanAction`, `RobotAction`,
        `end_situation`), or the MATRX editor's message (`name`, `situation`,
        `actionA`, `actionB`, `postsitu`, `html_content`). The client keeps its body."""
        if not isinstance(cp, Mapping):
            raise ValidationError.refused("cp", f"must be a mapping, got {type(cp).__name__}")
        return self._remember(Pattern.from_json(self._call("POST", f"/v1/episodes/{episode_id}/cps", dict(cp), timeout)))

    def report_outcome(
        self,
        episode_id: str,
        *,
        time_elapsed: int,
        remaining_rocks: int,
        victim_harm: int,
        success: bool,
        ticks_lasted: int = 0,
        timeout: Optional[float] = None,
    ) -> Dict[str, Any]:
        body: Dict[str, Any] = {"success": success}
        if not isinstance(success, bool):
            raise ValidationError.refused("success", "must be true or false")
        for name, value in (
            ("time_elapsed", time_elapsed),
            ("remaining_rocks", remaining_rocks),
            ("victim_harm", victim_harm),
            ("ticks_lasted", ticks_lasted),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValidationError.refused(name, f"must be a non-negative integer, got {value!r}")
            body[name] = value
        return self._call("POST", f"/v1/episodes/{episode_id}/outcome", body, timeout)
