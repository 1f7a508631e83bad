"""cpmem's JSON errors (`{"error": {"code", "message", "field"}}`) as exceptions."""

from __future__ import annotations

from typing import Optional


class CpmemError(Exception):
    """Anything that went wrong talking to cpmem."""


class TransportError(CpmemError):
    """cpmem could not be reached, or it answered something that is not cpmem JSON."""


class RequestTimeout(TransportError):
    """cpmem did not answer within the call's timeout (on the tick path, a few ms)."""


class ApiError(CpmemError):
    """cpmem answered with an error status."""

    def __init__(self, status: Optional[int], code: str, message: str, field: Optional[str] = None):
        self.status = status
        self.code = code
        self.message = message
        self.field = field
        where = f" (field {field!r})" if field else ""
        super().__init__(f"{status or 'refused before sending'} {code}: {message}{where}")


class ValidationError(ApiError, ValueError):
    """400/413/415/422: the request was malformed; `field` names the culprit. The client
    raises it too, with `status` None, for a value it refuses before sending (a location
    that is not text, a NaN reward): an agent's `except CpmemError` catches both."""

    @classmethod
    def refused(cls, field: str, message: str) -> "ValidationError":
        return cls(None, "invalid_input", message, field)


class AuthError(ApiError):
    """401: the API key is missing, unknown or revoked."""


class ForbiddenError(ApiError):
    """403: the key's role does not allow this."""


class NotFoundError(ApiError):
    """404: no such episode or CP."""


class ConflictError(ApiError):
    """409/412: e.g. an outcome reported twice, or a `cp_num` already stored."""


class UnavailableError(ApiError):
    """503: the store is unreachable; retry later."""


def error_for(status: int, code: str, message: str, field: Optional[str]) -> ApiError:
    if status == 401:
        cls = AuthError
    elif status == 403:
        cls = ForbiddenError
    elif status == 404:
        cls = NotFoundError
    elif status in (409, 412):
        cls = ConflictError
    elif status == 503:
        cls = UnavailableError
    elif 400 <= status < 500:
        cls = ValidationError
    else:
        cls = ApiError
    return cls(status, code, message, field)
