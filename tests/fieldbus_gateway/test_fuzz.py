"""Schema fuzzing (schemathesis 4.32.5) of every route through the gateway's OpenAPI spec, on a real uvicorn server
with the sim driver (time 20x real time), with the bearer token so that writes reach the PLC.

No 5xx other than the documented 502/503/504 (a PLC error, an unreachable or slow PLC), and every reply as the
spec documents it (status, content type, body schema); schema-invalid input must be refused. Deterministic:
Hypothesis is derandomized, without a database, with a fixed number of examples per route and mode. Schema-valid
input need not be accepted (an undeclared variable name is schema-valid and gets a documented 404), so
schemathesis' ``positive_data_acceptance`` check is left out. The spec's own examples must succeed.
"""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
import schemathesis
from hypothesis import given
from schemathesis import GenerationMode

from fieldbus_gateway.config import Settings
from fieldbus_gateway.main import create_app
from tests.fieldbus_gateway.conftest import AUTH, TOKEN
from tests.support.fuzz import cases, check_reply, deterministic, operations
from tests.support.server import running_server

SPEC = create_app(Settings(token=TOKEN)).openapi()
CASES, IDS = cases(operations(SPEC))
ALLOWED_5XX = {502, 503, 504}
EXAMPLES_PER_ROUTE = 60


@pytest.fixture(scope="module")
def base_url() -> Iterator[str]:
    with running_server(create_app(Settings(token=TOKEN, time_scale=20.0))) as url:
        yield url


@pytest.mark.parametrize(("operation", "mode"), CASES, ids=IDS)
def test_route_never_5xx_and_answers_as_documented(operation: schemathesis.APIOperation, mode: GenerationMode,
                                                   base_url: str) -> None:
    @given(case=operation.as_strategy(generation_mode=mode))
    @deterministic(EXAMPLES_PER_ROUTE)
    def fuzz(case: schemathesis.Case) -> None:
        check_reply(case, case.call(base_url=base_url, headers=AUTH, timeout=30), ALLOWED_5XX)

    fuzz()


def test_spec_examples_succeed(base_url: str) -> None:
    """The request examples in the spec (bodies and path names) work against the sim PLC."""
    schemas = SPEC["components"]["schemas"]
    name_param = SPEC["paths"]["/variables/{name}"]["put"]["parameters"][0]
    with httpx.Client(base_url=base_url, timeout=30, headers=AUTH) as client:
        (value,) = schemas["WriteValue"]["examples"]
        r = client.put(f"/variables/{name_param['schema']['examples'][0]}", json=value)
        assert r.status_code == 200, r.text
        for path, ref in (("/read", "ReadRequest"), ("/write", "WriteRequest"), ("/twincat", "LegacyRequest")):
            for example in schemas[ref]["examples"]:
                r = client.post(path, json=example)
                assert r.status_code == 200, f"{path} {example}: {r.status_code} {r.text[:300]}"
