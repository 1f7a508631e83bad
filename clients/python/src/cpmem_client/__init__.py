"""Client for cpmem: what a MATRX robot agent calls at episode start, on every tick,
when the human defines a collaboration pattern (CP), and at the end of the round.
`cpmem_client.matrx` adapts it to a MATRX agent (facts from a `State`, editor messages,
a memory that never raises into the world's loop)."""

from .client import Client
from .errors import (
    ApiError,
    AuthError,
    ConflictError,
    CpmemError,
    ForbiddenError,
    NotFoundError,
    RequestTimeout,
    TransportError,
    UnavailableError,
    ValidationError,
)
from .types import (
    Action,
    AgentState,
    Condition,
    DecisionScore,
    Episode,
    Fact,
    Match,
    MatchResult,
    NearMiss,
    Pattern,
    Step,
    UnknownTerm,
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
    "RequestTimeout",
    "AgentState",
    "Action",
    "Condition",
    "DecisionScore",
    "Episode",
    "Fact",
    "Match",
    "MatchResult",
    "NearMiss",
    "Pattern",
    "Step",
    "UnknownTerm",
]
