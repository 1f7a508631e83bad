"""Client for cpmem: what a MATRX robot agent calls at episode start, on every tick,
when the human defines a collaboration pattern (CP), and at the end of the round."""

from .client import Client
from .errors import (
    ApiError,
    AuthError,
    ConflictError,
    CpmemError,
    ForbiddenError,
    NotFoundError,
    TransportError,
    UnavailableError,
    ValidationError,
)
from .types import (
    AgentState,
    Condition,
    Episode,
    Fact,
    Match,
    MatchResult,
    Pattern,
    Step,
    Action,
)

__all__ = [
    "Client",
    "CpmemError",
    "ApiError",
    "AuthError",
    "ForbiddenError",
    "NotFoundError",
    "ConflictError",
    "ValidationError",
    "UnavailableError",
    "TransportError",
    "AgentState",
    "Action",
    "Condition",
    "Episode",
    "Fact",
    "Match",
    "MatchResult",
    "Pattern",
    "Step",
]
