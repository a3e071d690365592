"""Everyday mistakes with the ``deepbuilder`` command, run as a user runs it (a real subprocess): each ends in one
line on stderr that says what was expected, what came and what to do, with exit status 2 and no traceback, and
leaves no run folder behind. A cluster address that cannot work is refused within seconds."""

from __future__ import annotations

import http.server
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from agent.cli.common import default_manager_url
from tests.support.server import free_port

CLI = [sys.executable, "-m", "agent.cli", "--log-level", "WARNING"]


def _run(args: list[str], cwd: Path, timeout: float = 60.0) -> tuple[int, str, str, float]:
    t0 = time.monotonic()
    env = {k: v for k, v in os.environ.items() if not k.startswith("DEEPBUILDER_")}
    proc = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          env={**env, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    return proc.returncode, proc.stdout, proc.stderr, time.monotonic() - t0


def _one_line_error(code: int, out: str, err: str, *needles: str) -> str:
    assert "Traceback" not in err and "Traceback" not in out, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (code, err)
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith("deepbuilder ") and "expected" in line, line
    for needle in needles:
        assert needle in line, (needle, line)
    return line


@pytest.mark.parametrize(("args", "needles"), [
    (["eval", "runs/missing"], ["expected a run folder or model.zip", "runs/missing", "no such file or folder"]),
    (["train", "--resume", "--run-dir", "runs/missing"], ["to resume", "runs/missing", "no such folder",
                                                          "without --resume"]),
    (["execute", "runs/missing"], ["run folder", "runs/missing", "no such folder", "--random"]),
    (["execute", "--resume", "runs/missing"], ["record.json", "runs/missing"]),
    (["train", "--local", "--config", "{bad"], ["--config", "JSON object", "invalid JSON", "'{bad'"]),
    (["train", "--local", "--reward", "{bad"], ["--reward", "invalid JSON"]),
    (["train", "--local", "--reward", "nosuch"], ["preset of case a", "net", "paper", "stack", "'nosuch'"]),
    (["train", "--local", "--case", "b", "--reward", "nosuch"], ["preset of case b", "original", "'nosuch'"]),
    (["train", "--local", "--reward", '{"growth_per_levle": 1}'], ["'growth_per_levle'", "growth_per_level"]),
    (["train", "--local", "--config", '{"screenshot": true}'], ["unknown 'screenshot'", "valid keys:",
                                                                 "screenshots"]),
    (["train", "--local", "--case", "b", "--config", '{"encoder": "cp5"}'], ["'encoder'", "'cp5'"]),
    (["execute", "--random", "--config", "[1]"], ["--config", "JSON object", "a list"]),
    (["train", "--local", "--mean-reg", "1e-3"], ["backend sbx and algo sac", "backend 'sb3'"]),
    (["train", "--local", "--backend", "sbx", "--mean-reg", "-1"], ["coefficient >= 0", "-1"]),
    (["reproduce", "case-a", "--algos", "td3", "--backend", "sbx", "--mean-reg", "1e-3"], ["algo 'td3'"]),
])
def test_a_mistake_is_one_line_and_exit_2(tmp_path: Path, args: list[str], needles: list[str]) -> None:
    code, out, err, _ = _run(args, tmp_path)
    _one_line_error(code, out, err, *needles)
    assert not (tmp_path / "runs").exists()  # nothing was made


def test_eval_of_a_folder_without_run_json_says_so(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    code, out, err, _ = _run(["eval", "empty"], tmp_path)
    _one_line_error(code, out, err, "without run.json", "empty")


@pytest.fixture
def not_ray() -> Iterator[int]:
    """A port where an HTTP/1 server listens: something that is not Ray."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.BaseHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield int(server.server_address[1])
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.parametrize("kind", ["nobody", "malformed", "not_ray", "ray_client_nobody"])
def test_train_on_a_cluster_that_cannot_be_reached_fails_fast(tmp_path: Path, kind: str, not_ray: int) -> None:
    address = {"nobody": f"127.0.0.1:{free_port()}", "malformed": "nohost", "not_ray": f"127.0.0.1:{not_ray}",
               "ray_client_nobody": f"ray://127.0.0.1:{free_port()}"}[kind]
    code, out, err, seconds = _run(["train", "--cluster", address, "--plays", "1", "--run-dir", "runs/c"], tmp_path)
    line = _one_line_error(code, out, err, address)
    assert seconds < 30, seconds  # Ray itself retries for minutes
    assert ("does not speak gRPC" in line) == (kind == "not_ray"), line
    assert not (tmp_path / "runs").exists()  # no empty run folder


def test_train_on_auto_without_a_cluster_says_how_to_start_one(tmp_path: Path) -> None:
    if Path("/tmp/ray/ray_current_cluster").exists():
        pytest.skip("a Ray cluster runs on this machine: auto would find it")
    code, out, err, seconds = _run(["train", "--cluster", "auto", "--plays", "1", "--run-dir", "runs/c"], tmp_path)
    _one_line_error(code, out, err, "ray start --head", "auto")
    assert seconds < 30 and not (tmp_path / "runs").exists()


def test_cluster_train_rllib_reaches_its_command(tmp_path: Path) -> None:
    """`cluster train-rllib` used to die in main() (no --local among its options) before its command ran."""
    address = f"127.0.0.1:{free_port()}"
    code, out, err, _ = _run(["cluster", "train-rllib", "--address", address, "--plays", "1"], tmp_path)
    _one_line_error(code, out, err, "deepbuilder cluster", address)


def test_the_default_manager_url_follows_make_ups_variables() -> None:
    assert default_manager_url({}) == "http://127.0.0.1:8000"
    assert default_manager_url({"DEEPBUILDER_MANAGER_PORT": "8100"}) == "http://127.0.0.1:8100"
    assert default_manager_url({"DEEPBUILDER_HOST": "0.0.0.0", "DEEPBUILDER_MANAGER_PORT": "8100"}) == \
        "http://127.0.0.1:8100"  # a wildcard listen address is reached on loopback
    assert default_manager_url({"DEEPBUILDER_HOST": "10.0.0.5"}) == "http://10.0.0.5:8000"
    assert default_manager_url({"DEEPBUILDER_MANAGER_URL": "http://box:9000/", "DEEPBUILDER_MANAGER_PORT": "1"}) \
        == "http://box:9000"


def test_a_command_without_manager_url_reaches_the_manager_on_deepbuilder_manager_port(tmp_path: Path) -> None:
    """The platform started on another port (make up with DEEPBUILDER_MANAGER_PORT) is the one the CLI asks."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("DEEPBUILDER_")}
    proc = subprocess.run([*CLI, "train", "--plays", "1", "--run-dir", "runs/x"], capture_output=True, text=True,
                          timeout=60, cwd=tmp_path, env={**env, "DEEPBUILDER_MANAGER_PORT": str(port),
                                                         "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"http://127.0.0.1:{port}" in proc.stderr and "make up" in proc.stderr
