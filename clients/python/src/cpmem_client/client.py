"""A small synchronous client: MATRX's `decide_on_action` is synchronous, so is this.
One `httpx.Client` keeps the connection open between ticks."""

from __future__ import annotations

from typing import Any, Dict, Iterable, Mapping, Optional, Union

import httpx

from .errors import ApiError, TransportError, error_for
from .types import AgentState, Episode, Fact, MatchResult, Pattern

FactLike = Union[Fact, Mapping[str, Any]]


def _fact_json(fact: FactLike) -> Dict[str, Any]:
    return fact.to_json() if isinstance(fact, Fact) else dict(fact)


class Client:
    """`Client("http://127.0.0.1:8080", api_key="cpmem_...")`; a robot key suffices."""

    def __init__(
        self,
        base_url: str,
        api_key: str,
        timeout: float = 2.0,
        transport: Optional[httpx.BaseTransport] = None,
    ):
        self._http = httpx.Client(
            base_url=base_url.rstrip("/"),
            headers={"Authorization": f"Bearer {api_key}"},
            timeout=timeout,
            transport=transport,
        )

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _call(self, method: str, path: str, json: Any = None) -> Any:
        try:
            response = self._http.request(method, path, json=json)
        except httpx.HTTPError as e:
            raise TransportError(f"{method} {path}: {e}") from e
        if response.is_success:
            try:
                return response.json()
            except ValueError as e:
                raise TransportError(f"{method} {path}: answer is not JSON") from e
        try:
            error = response.json()["error"]
            raise error_for(response.status_code, error["code"], error["message"], error.get("field"))
        except (ValueError, KeyError, TypeError):
            raise ApiError(response.status_code, "unknown", response.text[:200]) from None

    def open_episode(self, participant: Union[str, int], round: int, condition: Optional[str] = None) -> Episode:
        """Opens an episode; `Episode.preload` is the memory to load in `initialize`."""
        body: Dict[str, Any] = {"participant": participant, "round": round}
        if condition is not None:
            body["condition"] = condition
        return Episode.from_json(self._call("POST", "/v1/episodes", body))

    def match(
        self,
        facts: Iterable[FactLike],
        episode_id: Optional[str] = None,
        *,
        limit: Optional[int] = None,
        explain: bool = False,
        executing_cp: Optional[str] = None,
        state: Optional[AgentState] = None,
    ) -> MatchResult:
        """The CPs that hold for this tick's facts, best first. Inside an episode its
        preload ranks first, and `state`/`executing_cp` add a `decision`."""
        body: Dict[str, Any] = {"facts": [_fact_json(f) for f in facts]}
        if limit is not None:
            body["limit"] = limit
        if explain:
            body["explain"] = True
        if episode_id is None:
            if executing_cp is not None or state is not None:
                raise ValueError("executing_cp and state need an episode_id")
            return MatchResult.from_json(self._call("POST", "/v1/match", body))
        if executing_cp is not None:
            body["executing_cp"] = executing_cp
        if state is not None:
            body["state"] = state.to_json()
        return MatchResult.from_json(self._call("POST", f"/v1/episodes/{episode_id}/match", body))

    def report_reward(self, episode_id: str, cp: str, state: AgentState, reward: float) -> Dict[str, Any]:
        body = {"cp": cp, "state": state.to_json(), "reward": reward}
        return self._call("POST", f"/v1/episodes/{episode_id}/reward", body)

    def add_cp(self, episode_id: str, cp: Mapping[str, Any]) -> Pattern:
        """Stores a CP the human defined, in cpmem's model or the MATRX editor's box
        format (`cp_name`, `situation` boxes, `HumanAction`, `RobotAction`)."""
        return Pattern.from_json(self._call("POST", f"/v1/episodes/{episode_id}/cps", dict(cp)))

    def report_outcome(
        self,
        episode_id: str,
        *,
        time_elapsed: int,
        remaining_rocks: int,
        victim_harm: int,
        success: bool,
        ticks_lasted: int = 0,
    ) -> Dict[str, Any]:
        body = {
            "time_elapsed": time_elapsed,
            "remaining_rocks": remaining_rocks,
            "victim_harm": victim_harm,
            "success": success,
            "ticks_lasted": ticks_lasted,
        }
        return self._call("POST", f"/v1/episodes/{episode_id}/outcome", body)
