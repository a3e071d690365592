"""OpenAPI documentation of the kit's error replies.

The kit's one handler (``services.app``) answers every domain and validation error with
``{"error": code, "detail": text, ...}``, not FastAPI's default ``HTTPValidationError``. A route (or a whole
router) documents the statuses it can return with ``responses=error_responses(404, 422, ...)``; a declared
422 also replaces FastAPI's default 422 schema, so generated clients and schema fuzzers see the real shape.
``Health`` documents ``/healthz``; ``operation_id`` and ``disambiguate_operation_ids`` make the short, unique operation
ids (``instances_create``) that generated clients name their methods after.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from fastapi.routing import APIRoute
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


class Health(BaseModel):
    """``GET /healthz``: the kit's three fields plus whatever the service's own check adds."""

    model_config = ConfigDict(extra="allow")

    status: str = Field(description='"ok", or what is wrong (the reply is then a 503)', examples=["ok"])
    service: str = Field(description="the service's name")
    version: str = Field(description="the service's version")


def operation_id(route: APIRoute) -> str:
    """A short, stable operation id: the route's first tag, then the words of its function's name that do not
    repeat the tag (``instances`` + ``create_instance`` -> ``instances_create``). Generated clients name their
    methods after it. ``disambiguate_operation_ids`` adds the HTTP method where two operations would share one."""
    tag = route.tags[0] if route.tags else ""
    tag = str(getattr(tag, "value", tag))
    forms = {tag, tag.removesuffix("s"), f"{tag}s"} if tag else set()
    words = [w for w in route.name.split("_") if w and w not in forms]
    return "_".join([tag, *words] if tag else words) or route.name


def disambiguate_operation_ids(spec: dict[str, Any]) -> dict[str, Any]:
    """Give operations that share an operation id their method as a suffix (``legacy_twincat_get`` and
    ``legacy_twincat_post``, one function serving two methods); raise if ids still collide, naming the operations,
    so that no spec ships with two. Changes ``spec`` in place (idempotent) and returns it."""
    by_id: dict[str, list[tuple[str, str, dict[str, Any]]]] = defaultdict(list)
    for path, operations in spec.get("paths", {}).items():
        for method, op in operations.items():
            if isinstance(op, dict) and "operationId" in op:
                by_id[op["operationId"]].append((method, path, op))
    for oid, group in by_id.items():
        if len(group) == 1:
            continue
        if len({method for method, _, _ in group}) < len(group):
            where = ", ".join(f"{method.upper()} {path}" for method, path, _ in group)
            raise ValueError(f"operation id {oid!r} is shared by {where}: rename a route's function or pass "
                             "operation_id=")
        for method, _, op in group:
            op["operationId"] = f"{oid}_{method}"
    return spec
