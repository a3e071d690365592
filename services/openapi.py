"""OpenAPI documentation of the kit's error replies.

The kit's one handler (``services.app``) answers every domain and validation error with
``{"error": code, "detail": text, ...}``, not FastAPI's default ``HTTPValidationError``. A route (or a whole
router) documents the statuses it can return with ``responses=error_responses(404, 422, ...)``; a declared
422 also replaces FastAPI's default 422 schema, so generated clients and schema fuzzers see the real shape.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

_DESCRIPTIONS = {
    400: "Bad request", 401: "Missing or wrong bearer token", 403: "Forbidden", 404: "Not found",
    409: "Conflict with the current state", 413: "Request body too large",
    422: "Invalid input: what was expected and what came", 429: "Too many requests",
    502: "A peer behind the service answered with an error", 503: "A peer behind the service is unreachable",
    504: "A peer behind the service timed out",
}


class ErrorBody(BaseModel):
    """The kit's error reply. Routes may add fields (e.g. a batch's per-item statuses)."""

    model_config = ConfigDict(extra="allow")

    error: str = Field(description="stable machine-readable code, e.g. invalid_input")
    detail: str = Field(description="what was expected and what came")


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries documenting the kit's error body for each status."""
    return {s: {"model": ErrorBody, "description": _DESCRIPTIONS.get(s, "Error")} for s in statuses}
