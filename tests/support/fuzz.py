"""What the services' schema-fuzz tests share (schemathesis 4.32.5 driven through Hypothesis directly,
since its pytest fixture integration breaks on pytest 9.2): the operations of a spec, the (operation, mode)
cases worth running, deterministic Hypothesis settings, and the check of one reply."""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import Any

import httpx
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis import GenerationMode
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_schema_conformance,
    status_code_conformance,
)

CHECKS = [status_code_conformance, content_type_conformance, response_schema_conformance, negative_data_rejection]
Case = tuple[schemathesis.APIOperation, GenerationMode]


def operations(spec: dict[str, Any]) -> list[schemathesis.APIOperation]:
    return [result.ok() for result in schemathesis.openapi.from_dict(spec).get_all_operations()]  # type: ignore[union-attr]


def cases(ops: list[schemathesis.APIOperation], *, negate_path: bool = True) -> tuple[list[Case], list[str]]:
    """(operation, mode) pairs and their test ids; negative input needs something to negate (a body or
    parameters; with ``negate_path=False`` path parameters do not count: an id that is any string)."""
    def negatable(op: schemathesis.APIOperation) -> bool:
        return len(op.body.items) > 0 or any(negate_path or p.location.value != "path" for p in op.iter_parameters())

    pairs = [(op, mode) for op in ops for mode in GenerationMode if mode is GenerationMode.POSITIVE or negatable(op)]
    return pairs, [f"{op.method.upper()} {op.path} {mode.value}" for op, mode in pairs]


def deterministic(max_examples: int) -> Callable[[Any], Any]:
    """Hypothesis settings for a fuzz test that runs the same examples every time."""
    return settings(max_examples=max_examples, derandomize=True, database=None, deadline=None,
                    suppress_health_check=list(HealthCheck))


def check_reply(case: schemathesis.Case, response: httpx.Response | Any, allowed_5xx: Collection[int] = (),
                checks: list[Any] = CHECKS) -> None:
    """No 5xx but the documented ones, and the reply as the spec documents it."""
    assert response.status_code < 500 or response.status_code in allowed_5xx, (
        f"{case.method} {case.formatted_path} {case.body!r:.300} -> {response.status_code}: {response.text[:300]}")
    case.validate_response(response, checks=checks)
