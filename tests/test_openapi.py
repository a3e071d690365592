"""The checked-in OpenAPI specs are the apps' own (run `make openapi` after changing a route)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "openapi"))

import generate  # noqa: E402

from services.openapi import disambiguate_operation_ids  # noqa: E402


@pytest.mark.parametrize("service", sorted(generate.SERVICES))
def test_spec_has_not_drifted(service: str) -> None:
    path = ROOT / "openapi" / f"{service}.json"
    assert path.exists(), f"openapi/{service}.json is missing: run `make openapi`"
    current = generate.render(generate.spec_of(generate.SERVICES[service]))
    assert path.read_text() == current, f"openapi/{service}.json differs from the app: run `make openapi`"


@pytest.mark.parametrize("service", sorted(generate.SERVICES))
def test_spec_documents_kit_routes(service: str) -> None:
    spec = json.loads((ROOT / "openapi" / f"{service}.json").read_text())
    assert "/healthz" in spec["paths"] and "/metrics" in spec["paths"]


_SNAKE = re.compile(r"[a-z][a-z0-9]*(?:_[a-z0-9]+)*")


@pytest.mark.parametrize("service", sorted(generate.SERVICES))
def test_operation_ids_are_short_snake_case_and_unique(service: str) -> None:
    """Generated clients name their methods after operation ids: ``instances_create``, not FastAPI's default
    ``create_instance_instances_post``."""
    spec = json.loads((ROOT / "openapi" / f"{service}.json").read_text())
    ids = [op["operationId"] for ops in spec["paths"].values() for op in ops.values()]
    assert len(ids) == len(set(ids)), f"duplicate operation ids: {sorted(i for i in ids if ids.count(i) > 1)}"
    bad = [i for i in ids if len(i) > 40 or not _SNAKE.fullmatch(i)]
    assert not bad, f"operation ids longer than 40 characters or not snake_case: {bad}"


def test_operation_ids_follow_tag_and_function_name() -> None:
    ops = {(m, p): op["operationId"] for s in generate.SERVICES
           for p, o in json.loads((ROOT / "openapi" / f"{s}.json").read_text())["paths"].items() for m, op in o.items()}
    assert ops["post", "/instances"] == "instances_create"
    assert ops["post", "/instances/{instance_id}/call"] == "instances_call"
    assert ops["get", "/healthz"] == "kit_healthz"
    # one function serving two methods gets the method as a suffix
    assert ops["get", "/twincat"] == "legacy_twincat_get" and ops["post", "/twincat"] == "legacy_twincat_post"


def test_colliding_operation_ids_are_refused() -> None:
    spec = {"paths": {"/a": {"get": {"operationId": "x"}}, "/b": {"get": {"operationId": "x"}}}}
    with pytest.raises(ValueError, match="'x' is shared by GET /a, GET /b"):
        disambiguate_operation_ids(spec)


def test_images_route_declares_a_binary_zip() -> None:
    spec = json.loads((ROOT / "openapi" / "instance_manager.json").read_text())
    ok = spec["paths"]["/instances/{instance_id}/images"]["get"]["responses"]["200"]
    assert ok["content"] == {"application/zip": {"schema": {"type": "string", "format": "binary"}}}


@pytest.mark.parametrize("service", sorted(generate.SERVICES))
def test_healthz_has_a_schema(service: str) -> None:
    spec = json.loads((ROOT / "openapi" / f"{service}.json").read_text())
    responses = spec["paths"]["/healthz"]["get"]["responses"]
    for status in ("200", "503"):
        assert responses[status]["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/Health"}
    assert set(spec["components"]["schemas"]["Health"]["required"]) == {"status", "service", "version"}
