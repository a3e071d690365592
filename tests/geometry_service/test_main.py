"""``python -m geometry_service`` serves on the port named by DEEPBUILDER_GEOMETRY_PORT (a real process)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from geometry_service.config import Settings
from tests.support.server import free_port

ROOT = Path(__file__).resolve().parents[2]


def test_settings_defaults_and_port_alias(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DEEPBUILDER_GEOMETRY_PORT", raising=False)
    assert Settings().port == 8001 and Settings().host == "127.0.0.1"
    monkeypatch.setenv("DEEPBUILDER_GEOMETRY_PORT", "9123")
    monkeypatch.setenv("DEEPBUILDER_GEOMETRY_LAYER_HEIGHT", "0.002")
    s = Settings()
    assert s.port == 9123 and s.print_params().layer_height == 0.002


def test_module_entry_point_serves() -> None:
    port = free_port()
    env = {**os.environ, "DEEPBUILDER_GEOMETRY_PORT": str(port), "DEEPBUILDER_LOG_LEVEL": "WARNING"}
    proc = subprocess.Popen([sys.executable, "-m", "geometry_service"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                r = httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1)
                break
            except httpx.TransportError:
                assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else "exited"
                assert time.monotonic() < deadline, "the service did not come up in 30 s"
                time.sleep(0.1)
        assert r.status_code == 200 and r.json()["service"] == "geometry-service"
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)
