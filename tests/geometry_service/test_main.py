"""``python -m geometry_service`` serves on the port named by DEEPBUILDER_GEOMETRY_PORT (a real process)."""

from __future__ import annotations

from pathlib import Path

import httpx
import pytest

from geometry_service.config import Settings
from tests.support.server import service_process

ROOT = Path(__file__).resolve().parents[2]


def test_settings_defaults_and_port_alias(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DEEPBUILDER_GEOMETRY_PORT", raising=False)
    assert Settings().port == 8001 and Settings().host == "127.0.0.1"
    monkeypatch.setenv("DEEPBUILDER_GEOMETRY_PORT", "9123")
    monkeypatch.setenv("DEEPBUILDER_GEOMETRY_LAYER_HEIGHT", "0.002")
    s = Settings()
    assert s.port == 9123 and s.print_params().layer_height == 0.002


def test_module_entry_point_serves() -> None:
    with service_process("geometry_service", "DEEPBUILDER_GEOMETRY_PORT") as url:
        r = httpx.get(f"{url}/healthz", timeout=5)
        assert r.status_code == 200 and r.json()["service"] == "geometry-service"
