"""Helpers of the agent benchmarks: a real instance manager in a subprocess on a free loopback port."""

from __future__ import annotations

import os
import platform
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def manager(
    token: str = "bench-token", max_instances: int = 8, extra_scenes: dict[str, str] | None = None
) -> Iterator[tuple[str, str]]:
    """``python -m instance_manager`` with its own data dir; yields (url, token); stops it on exit."""
    import json

    port = free_port()
    data = tempfile.mkdtemp(prefix="deepbuilder-bench-manager-")
    env = dict(
        os.environ,
        DEEPBUILDER_MANAGER_PORT=str(port),
        DEEPBUILDER_MANAGER_DATA_DIR=data,
        DEEPBUILDER_MANAGER_MAX_INSTANCES=str(max_instances),
        DEEPBUILDER_TOKEN=token,
        DEEPBUILDER_LOG_LEVEL="WARNING",
        DEEPBUILDER_MANAGER_EXTRA_SCENES=json.dumps(extra_scenes or {}),
        PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parent), os.environ.get("PYTHONPATH", "")]),
    )
    proc = subprocess.Popen([sys.executable, "-m", "instance_manager"], env=env)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                if httpx.get(url + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the instance manager did not come up on {url}")
            time.sleep(0.1)
        yield url, token
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()


def machine() -> str:
    return f"{platform.machine()} {os.cpu_count()}-core CPU, no GPU, Python {platform.python_version()}"


def command_line() -> str:
    return " ".join([Path(sys.executable).name, *sys.argv])
