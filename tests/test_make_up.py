"""`make up` starts every service on its defaults; `make down` and Ctrl-C stop them, leaving no process; a
service that ends (kill -9) is restarted with back-off, the others go on (scripts/supervise.py)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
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
    assert len(procs) >= 4, f"expected the supervisor's services and a worker, got {procs}"
    down = subprocess.run(["bash", "scripts/down.sh"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert down.returncode == 0, down.stdout + down.stderr
    assert proc.wait(30) == 0  # stopping on purpose is no error (make printed "Error 143" under honcho)
    assert_all_gone(procs)
    out = proc.stdout.read() if proc.stdout else ""
    for port in ports.values():
        assert f"127.0.0.1:{port}/docs" in out


def test_ctrl_c_stops_everything(platform: tuple[subprocess.Popen[str], dict[str, int], dict[str, str]]) -> None:
    proc, ports, _ = platform
    wait_healthy(ports)
    procs = descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal sends to the foreground group on Ctrl-C
    assert proc.wait(30) == 0
    assert_all_gone(procs)


def _cmdline(p: psutil.Process) -> list[str]:
    try:
        return list(p.cmdline())
    except psutil.Error:  # gone, or a zombie between an end and its restart
        return []


def _service_pid(root: int, module: str) -> int:
    found = [p.pid for p in descendants(root) if _cmdline(p)[1:3] == ["-m", module]]
    assert len(found) == 1, f"expected one {module} process under {root}, got {found}"
    return found[0]


def test_kill_9_of_the_manager_restarts_it_and_nothing_else(
        platform: tuple[subprocess.Popen[str], dict[str, int], dict[str, str]]) -> None:
    proc, ports, env = platform
    wait_healthy(ports)
    mgr = f"http://127.0.0.1:{ports['manager']}"
    inst = httpx.post(f"{mgr}/instances", json={"session": "up-k9", "scene": "block_drop", "config": {}}, timeout=30)
    assert inst.status_code == 201, inst.text
    others = {name: _service_pid(proc.pid, f"{name}_{kind}")
              for name, kind in (("geometry", "service"), ("fieldbus", "gateway"))}
    old = _service_pid(proc.pid, "instance_manager")
    t0 = time.monotonic()
    os.kill(old, signal.SIGKILL)
    wait_healthy({"manager": ports["manager"]}, timeout=20)
    back = time.monotonic() - t0
    print(f"manager back {back:.1f} s after kill -9")
    assert back < 15, f"expected the manager back within 15 s (1 s back-off + start), took {back:.1f} s"
    new = _service_pid(proc.pid, "instance_manager")
    assert new != old and proc.poll() is None
    assert {name: _service_pid(proc.pid, f"{name}_{kind}")
            for name, kind in (("geometry", "service"), ("fieldbus", "gateway"))} == others  # untouched
    assert not psutil.pid_exists(inst.json()["pid"]) or \
        psutil.Process(inst.json()["pid"]).status() == psutil.STATUS_ZOMBIE
    events = httpx.get(f"{mgr}/events", timeout=10).json()["events"]
    unclean = [e for e in events if e["kind"] == "unclean_restart"]
    assert len(unclean) == 1 and unclean[0]["previous_pid"] == old, events
    procs = descendants(proc.pid)
    down = subprocess.run(["bash", "scripts/down.sh"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert down.returncode == 0 and proc.wait(30) == 0, down.stdout + down.stderr
    assert_all_gone(procs)
    out = proc.stdout.read() if proc.stdout else ""
    ended = r"supervise\s*\| manager ended \(signal 9 \(SIGKILL\)\) after [\d.]+ s; restarting in 1\.0 s"
    assert re.search(ended, out), out[-3000:]
    assert re.search(rf"supervise\s*\| started manager \(pid {new}\)", out)
    assert "started after an unclean stop of the previous manager" in out


def test_supervisor_backs_off_a_crash_loop_and_stops_at_once(tmp_path: Path) -> None:
    """A process that ends at once is restarted after 0.2, 0.4, 0.8 s...; SIGTERM ends it all with 0."""
    procfile = tmp_path / "Procfile"
    procfile.write_text("# a comment\ncrashy: sh -c 'echo up; exit 3'\nsteady: sleep 600\n")
    env = {**os.environ, "DEEPBUILDER_SUPERVISE_BACKOFF_S": "0.2", "DEEPBUILDER_SUPERVISE_BACKOFF_MAX_S": "0.8"}
    sup = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "supervise.py"), str(procfile)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        time.sleep(3.5)
        steady = [p for p in descendants(sup.pid) if _cmdline(p)[:1] == ["sleep"]]
        assert len(steady) == 1
        sup.send_signal(signal.SIGTERM)
        assert sup.wait(10) == 0
    finally:
        if sup.poll() is None:
            os.killpg(sup.pid, signal.SIGKILL)
            sup.wait(5)
    out = sup.stdout.read() if sup.stdout else ""
    ended = r"crashy ended \(exit code 3\) after [\d.]+ s; restarting in ([\d.]+) s"
    delays = [float(d) for d in re.findall(ended, out)]
    assert delays[:4] == [0.2, 0.4, 0.8, 0.8], out
    assert out.count("crashy   | up") >= 4 and "steady ended" not in out
    assert "stopping on SIGTERM: crashy, steady" in out and out.rstrip().endswith("| stopped")
    assert_all_gone(steady, timeout=5)
