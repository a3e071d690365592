"""The checked-in OpenAPI specs are the apps' own (run `make openapi` after changing a route)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "openapi"))

import generate  # noqa: E402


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
