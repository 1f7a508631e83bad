"""A MATRX robot's memory over its whole life: open the episode in `initialize`, match
on every tick, step through a started CP, store the CPs its participant defines,
report rewards and the round's outcome.

Nothing here raises into MATRX's loop. Every call to cpmem has a short timeout; when
cpmem is slow or away the robot carries on without memory (a running CP keeps its
steps), calls pause with a growing backoff, and the outage is logged once (and its end
once). A request the server refuses is logged once per field and dropped.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Set, Tuple, TypeVar, Union

from ..client import Client
from ..errors import ApiError, AuthError, CpmemError, ForbiddenError, UnavailableError, ValidationError
from ..types import Action, AgentState, CpRef, Episode, MatchResult, Pattern, Step
from .editor import is_editor_message
from .world import WorldReader, WorldView, _own_id

log = logging.getLogger("cpmem_client.matrx")

T = TypeVar("T")


class CpRun:
    """A CP the robot is following. Each step may have a human and a robot action; the
    step is over when both are done (`robot_did()`, `human_did()`), then the next
    begins. `finished` once every step is over (the CP still runs until cpmem says
    stop: the study kept a finished CP until its end or start conditions said so)."""

    __slots__ = ("cp", "index", "start_state", "started_tick", "robot_done", "human_done", "ticks")

    def __init__(self, cp: Pattern, start_state: Optional[AgentState], started_tick: int):
        self.cp = cp
        self.index = 0
        self.start_state = start_state
        self.started_tick = started_tick
        self.robot_done = False
        self.human_done = False
        self.ticks = 0
        self._skip_empty()

    @property
    def step(self) -> Optional[Step]:
        return self.cp.steps[self.index] if self.index < len(self.cp.steps) else None

    @property
    def finished(self) -> bool:
        return self.index >= len(self.cp.steps)

    @property
    def robot_action(self) -> Optional[Action]:
        """What the robot should do now (None: nothing, or wait for the human)."""
        s = self.step
        return None if s is None or self.robot_done else s.robot

    @property
    def human_action(self) -> Optional[Action]:
        """What the human is expected to do now (None: nothing)."""
        s = self.step
        return None if s is None or self.human_done else s.human

    def robot_did(self) -> None:
        self.robot_done = True
        self._next_if_done()

    def human_did(self) -> None:
        self.human_done = True
        self._next_if_done()

    def _next_if_done(self) -> None:
        s = self.step
        if s is not None and (self.robot_done or s.robot is None) and (self.human_done or s.human is None):
            self.index += 1
            self.robot_done = self.human_done = False
            self._skip_empty()

    def _skip_empty(self) -> None:
        steps = self.cp.steps
        while self.index < len(steps) and steps[self.index].robot is None and steps[self.index].human is None:
            self.index += 1

    def __repr__(self) -> str:
        return f"CpRun({self.cp.name!r}, step {self.index + 1}/{len(self.cp.steps)})"


class Tick:
    """What one tick brought: the world as seen, cpmem's answer (None when it was not
    asked or did not answer), the CP that started or stopped, and the one running."""

    __slots__ = ("view", "result", "started", "stopped", "stop_reason", "running")

    def __init__(
        self,
        view: WorldView,
        result: Optional[MatchResult],
        running: Optional[CpRun],
        started: Optional[CpRun] = None,
        stopped: Optional[CpRun] = None,
        stop_reason: Optional[str] = None,
    ):
        self.view = view
        self.result = result
        self.running = running
        self.started = started
        self.stopped = stopped
        self.stop_reason = stop_reason


class RobotMemory:
    """`RobotMemory(url, key, participant=4081, round=2)`; call `initialize()` from the
    agent's `initialize` and `tick(state, agent_state)` from `decide_on_action`.

    `tick_timeout` bounds each tick's call (seconds); `call_timeout` bounds the rare
    calls (opening the episode, storing a CP, a reward, the outcome, fetching a body).
    `backoff` is the first and the longest pause after a failure."""

    def __init__(
        self,
        base_url: str,
        api_key: str,
        participant: Union[str, int],
        round: int,
        condition: Optional[str] = None,
        *,
        reader: Optional[WorldReader] = None,
        limit: Optional[int] = None,
        scope: Optional[str] = None,
        tick_timeout: float = 0.02,
        call_timeout: float = 0.5,
        backoff: Tuple[float, float] = (0.5, 30.0),
        client: Optional[Client] = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.client = client or Client(base_url, api_key, timeout=call_timeout)
        self.participant = participant
        self.round = round
        self.condition = condition
        self.reader = reader or WorldReader()
        self.limit = limit
        self.scope = scope
        self.tick_timeout = tick_timeout
        self.call_timeout = call_timeout
        self.backoff = backoff
        self.clock = clock
        self.episode: Optional[Episode] = None
        self.running: Optional[CpRun] = None
        self.last_stopped: Optional[CpRun] = None
        self.ticks = 0
        self.answered = 0
        self.failures = 0
        self._pause = 0.0
        self._retry_at = 0.0
        self._down = False
        self._refused: Set[Tuple[str, Optional[str]]] = set()
        self._pending_cps: List[Mapping[str, Any]] = []
        self.finished = False
        self._self_id: Optional[str] = None
        self._tick_failed = False

    # ---- calls that never raise -------------------------------------------------

    def _guard(self, what: str, call: Callable[[], T]) -> Optional[T]:
        if self.clock() < self._retry_at:
            return None
        try:
            value = call()
        except ValidationError as e:
            self._refused_once(what, e)
            return None
        except (AuthError, ForbiddenError, UnavailableError) as e:
            self._failed(what, e)
            return None
        except ApiError as e:
            # 404 or 409: this request is wrong, cpmem itself is fine.
            self._refused_once(what, e)
            return None
        except CpmemError as e:  # no answer in time, no connection, not cpmem
            self._failed(what, e)
            return None
        except Exception as e:  # a bug must not stop the world either
            self._failed(what, e)
            return None
        if self._down:
            log.warning("cpmem answers again (%s); the robot has its memory back", what)
            self._down = False
        self._pause = 0.0
        return value

    def _failed(self, what: str, e: Exception) -> None:
        self.failures += 1
        self._pause = self.backoff[0] if self._pause == 0.0 else min(self._pause * 2, self.backoff[1])
        self._retry_at = self.clock() + self._pause
        if not self._down:
            self._down = True
            log.warning(
                "cpmem did not answer %s (%s); the robot carries on without memory and retries with backoff",
                what,
                e,
            )

    def _refused_once(self, what: str, e: ApiError) -> None:
        key = (what, e.field)
        if key not in self._refused:
            self._refused.add(key)
            log.warning("cpmem refused %s: %s (logged once)", what, e)

    @property
    def online(self) -> bool:
        """The episode is open and cpmem answered the last call."""
        return self.episode is not None and not self._down

    # ---- life cycle --------------------------------------------------------------

    def initialize(self) -> bool:
        """Opens the episode (the preload's bodies are then in the client). Resets the
        run state, as MATRX calls `initialize` again for every new world."""
        self.running = None
        self.last_stopped = None
        self.finished = False
        self.ticks = 0
        self._self_id = None
        self._open()
        return self.episode is not None

    def _open(self) -> None:
        self.episode = self._guard(
            "the episode's opening",
            lambda: self.client.open_episode(self.participant, self.round, self.condition, timeout=self.call_timeout),
        )

    @property
    def preload(self) -> List[Pattern]:
        return list(self.episode.preload) if self.episode is not None else []

    def tick(self, state: Any, agent_state: Optional[AgentState] = None, self_id: Optional[str] = None) -> Tick:
        """Reads the world, asks cpmem what holds and what to do, and starts or stops
        the CP run accordingly. `agent_state` lets cpmem choose between several holding
        CPs by their rewards (UCB); without it the best match starts."""
        self.ticks += 1
        try:
            return self._tick(state, agent_state, self_id)
        except Exception as e:  # e.g. a user's predicate failing on an odd object
            if not self._tick_failed:
                self._tick_failed = True
                log.exception("a tick failed (%s); the robot carries on without memory this tick (logged once)", e)
            return Tick(WorldView([], []), None, self.running)

    def _tick(self, state: Any, agent_state: Optional[AgentState], self_id: Optional[str]) -> Tick:
        if self_id is None:
            # Looking the robot up in a MATRX State is a search; its id never changes.
            self_id = self._self_id = self._self_id or _own_id(state)
        view = self.reader.read(state, self_id)
        running = self.running
        if running is not None:
            running.ticks += 1
        if self.finished:
            return Tick(view, None, running)
        if self.episode is None:
            if self.clock() < self._retry_at:
                return Tick(view, None, running)
            self._open()
            if self.episode is None:
                return Tick(view, None, running)
        self._flush_pending()
        episode_id = self.episode.id
        result = self._guard(
            "a tick",
            lambda: self.client.match(
                view.facts,
                episode_id,
                limit=self.limit,
                scope=self.scope,
                executing_cp=running.cp.id if running is not None else None,
                state=agent_state if running is None else None,
                timeout=self.tick_timeout,
            ),
        )
        if result is None:
            return Tick(view, None, running)
        self.answered += 1
        if running is not None:
            if result.decision == "stop":
                self.running = None
                self.last_stopped = running
                return Tick(view, result, None, stopped=running, stop_reason=result.stop_reason)
            return Tick(view, result, running)
        start = result.start_cp
        if start is None and agent_state is None and result.matches:
            start = result.matches[0].id
        if start is None or any(m.id == start and m.end_conditions_hold for m in result.matches):
            # A CP whose end already holds would stop on the next tick having done
            # nothing (the study started it anyway, and stopped it at once).
            return Tick(view, result, None)
        body = self.cp(start)
        if body is None:
            return Tick(view, result, None)
        run = CpRun(body, agent_state, self.ticks)
        self.running = run
        return Tick(view, result, run, started=run)

    def cp(self, ref: CpRef) -> Optional[Pattern]:
        """A body the robot knows, by id, cp_num or name; an unknown id is fetched."""
        known = self.client.known_cp(ref)
        if known is not None or not isinstance(ref, str):
            return known
        return self._guard("a CP's body", lambda: self.client.get_cp(ref, timeout=self.call_timeout))

    # ---- what the participant defines -------------------------------------------

    def handle_message(self, content: Any) -> Optional[Pattern]:
        """Stores an editor CP message (other messages are ignored: None). When cpmem is
        away the message waits and is sent on a later tick."""
        if not is_editor_message(content):
            return None
        return self.add_cp(content)

    def add_cp(self, cp: Mapping[str, Any]) -> Optional[Pattern]:
        """Stores a CP (any shape cpmem takes); it is part of the memory at once."""
        if self.episode is None or self.clock() < self._retry_at:
            self._pending_cps.append(cp)
            return None
        episode_id = self.episode.id
        before = self.failures
        stored = self._guard("a new CP", lambda: self.client.add_cp(episode_id, cp, timeout=self.call_timeout))
        if stored is None and self.failures > before:
            self._pending_cps.append(cp)
        return stored

    def _flush_pending(self) -> None:
        # add_cp queues a CP again when cpmem fails; stop at the first failure.
        pending, self._pending_cps = self._pending_cps, []
        for i, cp in enumerate(pending):
            self.add_cp(cp)
            if self._down:
                self._pending_cps.extend(pending[i + 1 :])
                return

    # ---- rewards and the end -------------------------------------------------------

    def reward(
        self,
        reward: float,
        *,
        run: Optional[CpRun] = None,
        cp: Optional[CpRef] = None,
        state: Optional[AgentState] = None,
    ) -> Optional[Dict[str, Any]]:
        """Reports a reward for a CP run (default: the one that just stopped, else the
        one running) in the state it started in; `cp`/`state` override them."""
        run = run or self.last_stopped or self.running
        ref = cp if cp is not None else (run.cp.id if run is not None else None)
        cell = state if state is not None else (run.start_state if run is not None else None)
        if self.episode is None or ref is None:
            return None
        if cell is None:
            self._refused_once("a reward", ValidationError.refused("state", "a reward needs the state the CP started in"))
            return None
        episode_id = self.episode.id
        return self._guard(
            "a reward", lambda: self.client.report_reward(episode_id, ref, cell, reward, timeout=self.call_timeout)
        )

    def finish(
        self,
        *,
        time_elapsed: int,
        remaining_rocks: int,
        victim_harm: int,
        success: bool,
        ticks_lasted: int = 0,
    ) -> Optional[Dict[str, Any]]:
        """Reports the round's outcome (once); later ticks no longer ask cpmem."""
        if self.episode is None or self.finished:
            return None
        episode_id = self.episode.id
        outcome = self._guard(
            "the outcome",
            lambda: self.client.report_outcome(
                episode_id,
                time_elapsed=time_elapsed,
                remaining_rocks=remaining_rocks,
                victim_harm=victim_harm,
                success=success,
                ticks_lasted=ticks_lasted,
                timeout=self.call_timeout,
            ),
        )
        self.finished = outcome is not None
        return outcome

    def close(self) -> None:
        try:
            self.client.close()
        except Exception:  # closing must not fail the world's shutdown
            pass
