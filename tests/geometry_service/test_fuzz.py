"""Schema fuzzing (schemathesis 4.32.5) of every route through the app's own OpenAPI spec, on a real uvicorn server.

Bad input must never give a 5xx, and every reply must be one the spec documents (status, content type, body
schema); schema-invalid input must be refused. Deterministic: Hypothesis is derandomized, without a database,
and the number of examples per route and mode is fixed. Schema-valid input need not be accepted: a mesh can
match the schema without being a closed solid (JSON Schema cannot say "watertight") and then gets a documented
422, so schemathesis' ``positive_data_acceptance`` check is left out. The spec's own examples must succeed.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_schema_conformance,
    status_code_conformance,
)

from geometry_service.config import Settings
from geometry_service.main import create_app
from tests.support.server import running_server

SETTINGS = Settings(max_vertices=5000, max_faces=10000)
SPEC = create_app(SETTINGS).openapi()
OPERATIONS = [result.ok() for result in schemathesis.openapi.from_dict(SPEC).get_all_operations()]
#: (operation, mode) pairs; negative input needs something to negate (a body or parameters)
CASES = [(op, mode) for op in OPERATIONS for mode in GenerationMode
         if mode is GenerationMode.POSITIVE or any(True for _ in op.iter_parameters()) or len(op.body.items) > 0]
IDS = [f"{op.method.upper()} {op.path} {mode.value}" for op, mode in CASES]
CHECKS = [status_code_conformance, content_type_conformance, response_schema_conformance, negative_data_rejection]
EXAMPLES_PER_ROUTE = 30


@pytest.fixture(scope="module")
def base_url() -> Iterator[str]:
    with running_server(create_app(SETTINGS)) as url:
        yield url


@pytest.mark.parametrize(("operation", "mode"), CASES, ids=IDS)
def test_route_never_5xx_and_answers_as_documented(operation: schemathesis.APIOperation, mode: GenerationMode,
                                                   base_url: str) -> None:
    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(max_examples=EXAMPLES_PER_ROUTE, derandomize=True, database=None, deadline=None,
              suppress_health_check=list(HealthCheck))
    def fuzz(case: schemathesis.Case) -> None:
        response = case.call(base_url=base_url, timeout=30)
        assert response.status_code < 500, f"{case.method} {case.path} -> {response.status_code}: {response.text[:300]}"
        case.validate_response(response, checks=CHECKS)

    fuzz()


def test_spec_examples_succeed(base_url: str) -> None:
    """Every POST route documents a request example in the spec, and that example is answered with 200."""
    posts = {path: ops["post"] for path, ops in SPEC["paths"].items() if "post" in ops}
    assert set(posts) == {"/printability", "/toolpath", "/union", "/sdf", "/measure", "/export"}
    schemas = SPEC["components"]["schemas"]
    with httpx.Client(base_url=base_url, timeout=30) as client:
        for path, op in posts.items():
            ref = op["requestBody"]["content"]["application/json"]["schema"]["$ref"].rsplit("/", 1)[-1]
            (example,) = schemas[ref]["examples"]
            r = client.post(path, json=example)
            assert r.status_code == 200, f"{path}: {r.status_code} {r.text[:300]}"
    assert client.is_closed
