"""`make up` starts every service on its defaults; `make down` and Ctrl-C stop them, leaving no process."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import psutil
import pytest

from tests.support.server import free_port

ROOT = Path(__file__).resolve().parents[1]
VENV = os.environ.get("VIRTUAL_ENV") or str(ROOT / ".venv")


@pytest.fixture
def platform(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], dict[str, int], dict[str, str]]]:
    ports = {"manager": free_port(), "geometry": free_port(), "gateway": free_port()}
    env = {
        **os.environ,
        "DEEPBUILDER_RUN_DIR": str(tmp_path / "run"),
        "DEEPBUILDER_MANAGER_PORT": str(ports["manager"]),
        "DEEPBUILDER_GEOMETRY_PORT": str(ports["geometry"]),
        "DEEPBUILDER_GATEWAY_PORT": str(ports["gateway"]),
        "DEEPBUILDER_MANAGER_DATA_DIR": str(tmp_path / "data"),
    }
    proc = subprocess.Popen(
        ["bash", "scripts/up.sh", VENV], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, start_new_session=True,
    )
    try:
        yield proc, ports, env
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


def wait_healthy(ports: dict[str, int], timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    pending = dict(ports)
    while pending and time.monotonic() < deadline:
        for name, port in list(pending.items()):
            try:
                if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                    del pending[name]
            except httpx.HTTPError:
                pass
        time.sleep(0.2)
    assert not pending, f"expected every service healthy within {timeout} s, still waiting for {sorted(pending)}"


def descendants(pid: int) -> list[psutil.Process]:
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def assert_all_gone(procs: list[psutil.Process], timeout: float = 15.0) -> None:
    _, alive = psutil.wait_procs(procs, timeout=timeout)
    assert not alive, f"expected no process left, found {[p.info if hasattr(p, 'info') else p for p in alive]}"


def test_make_up_then_down(platform: tuple[subprocess.Popen[str], dict[str, int], dict[str, str]]) -> None:
    proc, ports, env = platform
    wait_healthy(ports)
    # one simulation worker too, so that stopping must also end a grandchild
    r = httpx.post(f"http://127.0.0.1:{ports['manager']}/instances",
                   json={"session": "up-test", "scene": "block_drop", "config": {}}, timeout=30)
    assert r.status_code == 201, r.text
    procs = descendants(proc.pid)
    assert len(procs) >= 4, f"expected honcho's services and a worker, got {procs}"
    down = subprocess.run(["bash", "scripts/down.sh"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert down.returncode == 0, down.stdout + down.stderr
    assert proc.wait(30) is not None
    assert_all_gone(procs)
    out = proc.stdout.read() if proc.stdout else ""
    for port in ports.values():
        assert f"127.0.0.1:{port}/docs" in out


def test_ctrl_c_stops_everything(platform: tuple[subprocess.Popen[str], dict[str, int], dict[str, str]]) -> None:
    proc, ports, _ = platform
    wait_healthy(ports)
    procs = descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends to the foreground group on Ctrl-C
    proc.wait(30)
    assert_all_gone(procs)
