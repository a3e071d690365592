"""Domain errors of the kit. One shallow hierarchy; one handler maps them to HTTP.

Every error carries a stable machine-readable ``code`` and a human ``detail`` that
says what was expected and what came.
"""

from __future__ import annotations

from typing import Any


class DeepbuilderError(Exception):
    """Base of all domain errors. ``status`` is the HTTP status the handler uses."""

    status: int = 500
    code: str = "internal_error"

    def __init__(self, detail: str, *, code: str | None = None, extra: dict[str, Any] | None = None):
        super().__init__(detail)
        self.detail = detail
        if code is not None:
            self.code = code
        self.extra = extra or {}

    def to_dict(self) -> dict[str, Any]:
        return {"error": self.code, "detail": self.detail, **self.extra}


class InvalidInput(DeepbuilderError):
    status, code = 422, "invalid_input"


class NotFound(DeepbuilderError):
    status, code = 404, "not_found"


class Unauthorized(DeepbuilderError):
    status, code = 401, "unauthorized"


class Forbidden(DeepbuilderError):
    status, code = 403, "forbidden"


class Conflict(DeepbuilderError):
    status, code = 409, "conflict"


class PayloadTooLarge(DeepbuilderError):
    status, code = 413, "payload_too_large"


class TooManyRequests(DeepbuilderError):
    status, code = 429, "too_many_requests"


class Unavailable(DeepbuilderError):
    status, code = 503, "unavailable"


class UpstreamError(DeepbuilderError):
    """A peer behind the service (a worker, a PLC) failed while answering."""

    status, code = 502, "upstream_error"


class Timeout(DeepbuilderError):
    status, code = 504, "timeout"
