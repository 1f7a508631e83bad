"""cpmem for a MATRX robot agent: facts from a `State` in the study's words
(`WorldReader`), the CP editor's messages (`is_editor_message`, `editor_message`), and
`RobotMemory`, the helpers for the agent's whole life that never raise into MATRX's
loop. Importing this needs no MATRX; the agent that uses it does.

    class Robot(AgentBrain):
        def initialize(self):
            self.memory.initialize()
        def decide_on_action(self, state):
            for content in self.received_messages:
                self.memory.handle_message(content)
            self.received_messages.clear()
            tick = self.memory.tick(state, agent_state)
            action = tick.running.robot_action if tick.running else None
            ...
"""

from .editor import box_html, editor_message, is_editor_message
from .memory import CpRun, RobotMemory, Tick
from .reward import StudyReward
from .world import (
    STUDY_ACTORS,
    STUDY_OBJECTS,
    RockPile,
    Seen,
    WorldReader,
    WorldView,
    inherits,
    study_distance,
    study_footprint,
)

__all__ = [
    "CpRun",
    "RobotMemory",
    "RockPile",
    "STUDY_ACTORS",
    "STUDY_OBJECTS",
    "Seen",
    "StudyReward",
    "Tick",
    "WorldReader",
    "WorldView",
    "box_html",
    "editor_message",
    "inherits",
    "is_editor_message",
    "study_distance",
    "study_footprint",
]
