"""Starting and ending worker processes: a socket pair on a passed fd, a new session (so the
whole process group can be signalled), a death signal tied to the parent, and a tag in the
environment plus a pid file so that a later manager can find leftovers of one that died.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import psutil

logger = logging.getLogger(__name__)

#: environment variable carrying the worker's tag: ``<run_dir>|<instance id>``
TAG_ENV = "DEEPBUILDER_WORKER_TAG"
#: environment variable carrying the fd number of the worker's socket end
FD_ENV = "DEEPBUILDER_WORKER_FD"
#: environment variable carrying the manager's pid (the worker exits if its parent already changed)
PARENT_ENV = "DEEPBUILDER_MANAGER_PID"
_PR_SET_PDEATHSIG = 1


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask Linux to send ``sig`` to this process when its parent dies; False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


#: one BLAS / OpenMP thread per worker unless the environment says otherwise: workers run side by side, one per
#: session, and OpenBLAS's default threads made the CP encoder of the printing scene 4-8 times slower under load
#: (bench/printing_encoders.py)
WORKER_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@dataclass
class Spawned:
    """A started worker: its process and the parent's end of the socket pair."""

    proc: subprocess.Popen[bytes]
    sock: socket.socket
    pid_file: Path | None


def spawn_worker(run_dir: Path, instance_id: str, *, module: str = "simulation.worker",
                 log_path: Path | None = None, env: dict[str, str] | None = None) -> Spawned:
    """Start ``python -m <module>`` with one end of a socket pair; stdout/stderr go to ``log_path``
    (or nowhere). Writes ``<run_dir>/<pid>.pid`` holding the tag."""
    parent, child = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
    tag = f"{run_dir}|{instance_id}"
    child_env = {**WORKER_THREADS, **os.environ, **(env or {}), TAG_ENV: tag, FD_ENV: str(child.fileno()),
                 PARENT_ENV: str(os.getpid()), "PYTHONUNBUFFERED": "1"}
    out: Any = subprocess.DEVNULL
    log_file = None
    if log_path is not None:
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log_file = open(log_path, "ab")  # noqa: SIM115 - handed to the child, closed below
        out = log_file
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", module], stdin=subprocess.DEVNULL, stdout=out, stderr=out,
            pass_fds=(child.fileno(),), start_new_session=True, env=child_env, close_fds=True,
        )
    finally:
        child.close()
        if log_file is not None:
            log_file.close()
    pid_file: Path | None = None
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        pid_file = run_dir / f"{proc.pid}.pid"
        pid_file.write_text(tag)
    except OSError:
        logger.warning("could not write a pid file for worker %d in %s", proc.pid, run_dir)
    return Spawned(proc, parent, pid_file)


def signal_group(pid: int, sig: int) -> None:
    """Send ``sig`` to the process group led by ``pid`` (workers run in their own session)."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, sig)


def is_tagged_worker(pid: int, run_dir: Path) -> bool:
    """True when ``pid`` is alive and carries a worker tag of ``run_dir``."""
    try:
        env = psutil.Process(pid).environ()
    except (psutil.Error, OSError):
        return False
    return env.get(TAG_ENV, "").startswith(f"{run_dir}|")


def end_leftovers(run_dir: Path, *, grace_s: float = 1.0) -> list[int]:
    """End workers that an earlier manager of ``run_dir`` left behind; return their pids.

    Reads the pid files, checks each process's tag (a reused pid without the tag is left
    alone), sends SIGTERM then SIGKILL to its group, and removes the pid files."""
    found: list[int] = []
    if not run_dir.is_dir():
        return found
    for pid_file in run_dir.glob("*.pid"):
        try:
            pid = int(pid_file.stem)
        except ValueError:
            continue
        if pid != os.getpid() and is_tagged_worker(pid, run_dir):
            found.append(pid)
            signal_group(pid, signal.SIGTERM)
            signal_group(pid, signal.SIGCONT)
        pid_file.unlink(missing_ok=True)
    deadline = time.monotonic() + grace_s
    for pid in found:
        while time.monotonic() < deadline and psutil.pid_exists(pid) and is_tagged_worker(pid, run_dir):
            time.sleep(0.02)
        if is_tagged_worker(pid, run_dir):
            signal_group(pid, signal.SIGKILL)
    if found:
        logger.warning("ended %d worker(s) left by an earlier manager: %s", len(found), found)
    return found
