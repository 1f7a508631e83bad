"""The study's reward for a CP run, as a default the agent may replace: the progress
towards the goal while the CP ran, minus the ticks the robot stood idle, minus 15 for
every time the victim was hit, plus 10 if the round was won or -50 if it was lost (only
on the round's last reward)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional


@dataclass
class StudyReward:
    """Tracks one CP run: `start(distance)` when it starts, `tick(...)` every tick,
    `value(...)` when it stops. `distance` is how far the world is from the goal
    (e.g. `study_distance(state)`); its decrease is the progress."""

    harm_weight: float = 15.0
    success_bonus: float = 10.0
    failure_penalty: float = -50.0
    start_distance: int = 0
    distance: int = 0
    idle_ticks: int = 0
    victim_harm: int = 0

    def start(self, distance: int) -> None:
        self.start_distance = self.distance = distance
        self.idle_ticks = 0
        self.victim_harm = 0

    def tick(self, distance: int, *, idle: bool = False, victim_hits: int = 0) -> None:
        self.distance = distance
        self.idle_ticks += 1 if idle else 0
        self.victim_harm += victim_hits

    def value(self, success: Optional[bool] = None) -> float:
        """`success` only on the round's final reward (None otherwise)."""
        end = 0.0 if success is None else (self.success_bonus if success else self.failure_penalty)
        progress = self.start_distance - self.distance
        return float(progress - self.idle_ticks - self.harm_weight * self.victim_harm + end)
