"""A real instance manager process for the manager benchmarks (free loopback port, temp data dir)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

from services.process import set_parent_death_signal

ROOT = Path(__file__).resolve().parents[1]


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when this process dies, so that a killed run leaves no manager
    (the manager then ends its workers)."""
    set_parent_death_signal(signal.SIGTERM)
TOKEN = "bench-token"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
TEST_SCENES = {"crashy": "tests.instance_manager.scenes:CrashyScene"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class BenchManager:
    def __init__(self, **settings: Any) -> None:
        self.settings_note = ", ".join(f"{k}={v}" for k, v in settings.items()) or "default settings"
        self.tmp = tempfile.TemporaryDirectory(prefix="deepbuilder-bench-")
        self.port = free_port()
        env = {**os.environ, "PYTHONPATH": str(ROOT), "DEEPBUILDER_TOKEN": TOKEN, "DEEPBUILDER_LOG_LEVEL": "WARNING"}
        base = {"PORT": self.port, "DATA_DIR": self.tmp.name, "EXTRA_SCENES": json.dumps(TEST_SCENES),
                "MAX_INSTANCES": 16}
        base.update({k.upper(): v for k, v in settings.items()})
        env.update({f"DEEPBUILDER_MANAGER_{k}": str(v) for k, v in base.items()})
        self.proc = subprocess.Popen([sys.executable, "-m", "instance_manager"], cwd=ROOT, env=env,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                     preexec_fn=_die_with_parent)
        self.url = f"http://127.0.0.1:{self.port}"
        # the admin token on every request: the benchmark drives sessions it did not all open itself
        self.client = httpx.Client(base_url=self.url, timeout=60, headers=AUTH)
        deadline = time.monotonic() + 30
        while True:
            try:
                if self.client.get("/healthz").status_code == 200:
                    return
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("manager did not start")
            time.sleep(0.05)

    def start(self, session: str, scene: str = "block_drop", config: dict[str, Any] | None = None) -> dict[str, Any]:
        r = self.client.post("/instances", json={"session": session, "scene": scene, "config": config or {}})
        r.raise_for_status()
        return dict(r.json())

    def close(self) -> None:
        self.client.close()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.tmp.cleanup()


def timed(fn: Callable[[], object], n: int) -> list[float]:
    """``n`` timings of ``fn`` in seconds, after a warm-up of up to 200 calls."""
    for _ in range(min(200, n)):
        fn()
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


def pct(samples: list[float], q: float) -> float:
    s = sorted(samples)
    return s[min(len(s) - 1, int(len(s) * q))]
