#!/usr/bin/env python3
"""Run the processes of a Procfile, restart any that ends, stop them all on SIGTERM/SIGINT (``make up``).

What honcho did (one line per output line, prefixed with the process's name), plus what compose's
``restart: unless-stopped`` does: a process that ends -- crash, ``kill -9``, exit -- is started again after a
back-off that doubles from ``DEEPBUILDER_SUPERVISE_BACKOFF_S`` (1 s) up to ``DEEPBUILDER_SUPERVISE_BACKOFF_MAX_S``
(30 s) and resets once it has run ``DEEPBUILDER_SUPERVISE_RESET_S`` (30 s). Every end and restart is a line in
the log. SIGTERM (``make down``), SIGINT (Ctrl-C) or SIGHUP stop every process (SIGTERM to its process group,
SIGKILL after ``DEEPBUILDER_SUPERVISE_GRACE_S``, 8 s) and exit 0: stopping on purpose is no error.

Each process runs in its own session (a Ctrl-C reaches only this supervisor, which then stops them in turn)
and gets SIGTERM should this supervisor die. Standard library only.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

PR_SET_PDEATHSIG = 1


def _env_float(name: str, default: float) -> float:
    try:
        return float(os.environ.get(name, default))
    except ValueError:
        return default


BACKOFF_S = _env_float("DEEPBUILDER_SUPERVISE_BACKOFF_S", 1.0)
BACKOFF_MAX_S = _env_float("DEEPBUILDER_SUPERVISE_BACKOFF_MAX_S", 30.0)
RESET_S = _env_float("DEEPBUILDER_SUPERVISE_RESET_S", 30.0)
GRACE_S = _env_float("DEEPBUILDER_SUPERVISE_GRACE_S", 8.0)

_print_lock = threading.Lock()


def say(name: str, text: str) -> None:
    with _print_lock:
        sys.stdout.write(f"{time.strftime('%H:%M:%S')} {name:<9}| {text}\n")
        sys.stdout.flush()


def log(text: str) -> None:
    say("supervise", text)


_libc = ctypes.CDLL(None, use_errno=True)  # loaded here: the child before exec only calls into it


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the supervisor dies."""
    _libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def _how(code: int) -> str:
    if code < 0:
        try:
            return f"signal {-code} ({signal.Signals(-code).name})"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


@dataclass
class Service:
    name: str
    command: str
    proc: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    failures: int = 0  #: ends in a row without RESET_S of uptime
    restart_at: float | None = None
    restarts: int = 0
    readers: list[threading.Thread] = field(default_factory=list)

    def start(self) -> None:
        self.proc = subprocess.Popen(
            ["/bin/sh", "-c", f"exec {self.command}"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=_die_with_parent,
        )
        self.started = time.monotonic()
        self.restart_at = None
        reader = threading.Thread(target=self._relay, args=(self.proc,), daemon=True)
        reader.start()
        self.readers = [reader]
        log(f"started {self.name} (pid {self.proc.pid}): {self.command}")

    def _relay(self, proc: subprocess.Popen[bytes]) -> None:
        assert proc.stdout is not None
        for line in iter(proc.stdout.readline, b""):
            say(self.name, line.decode(errors="replace").rstrip("\n"))
        proc.stdout.close()

    def signal_group(self, sig: int) -> None:
        """Signal the process's group (its own session): the process and anything it left in it."""
        if self.proc is not None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, sig)


def read_procfile(path: Path) -> list[Service]:
    services = []
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        name, sep, command = line.partition(":")
        if not sep or not name.strip() or not command.strip():
            raise SystemExit(f"supervise: expected 'name: command' in {path}, got {raw!r}")
        services.append(Service(name.strip(), command.strip()))
    if not services:
        raise SystemExit(f"supervise: expected at least one 'name: command' line in {path}, got none")
    return services


def run(services: list[Service]) -> int:
    stop: list[str] = []

    def on_signal(signum: int, _frame: object) -> None:
        if not stop:
            stop.append(signal.Signals(signum).name)

    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, on_signal)
    for s in services:
        s.start()
    while not stop:
        now = time.monotonic()
        for s in services:
            if s.proc is not None and s.restart_at is None:
                code = s.proc.poll()
                if code is None:
                    continue
                s.signal_group(signal.SIGKILL)  # whatever it left in its group goes with it
                for r in s.readers:
                    r.join(timeout=1.0)
                uptime = now - s.started
                s.failures = 1 if uptime >= RESET_S else s.failures + 1
                delay = min(BACKOFF_MAX_S, BACKOFF_S * 2 ** (s.failures - 1))
                s.restart_at = now + delay
                log(f"{s.name} ended ({_how(code)}) after {uptime:.1f} s; restarting in {delay:.1f} s "
                    f"(restart {s.restarts + 1}; back-off doubles up to {BACKOFF_MAX_S:g} s, resets after "
                    f"{RESET_S:g} s up)")
            elif s.restart_at is not None and now >= s.restart_at:
                s.restarts += 1
                s.start()
        time.sleep(0.05)
    return shutdown(services, stop[0])


def shutdown(services: list[Service], why: str) -> int:
    log(f"stopping on {why}: {', '.join(s.name for s in services)}")
    for s in services:
        s.signal_group(signal.SIGTERM)
        s.signal_group(signal.SIGCONT)
    deadline = time.monotonic() + GRACE_S
    while time.monotonic() < deadline and any(s.proc is not None and s.proc.poll() is None for s in services):
        time.sleep(0.05)
    for s in services:
        if s.proc is not None and s.proc.poll() is None:
            log(f"{s.name} did not stop within {GRACE_S:g} s: SIGKILL")
        s.signal_group(signal.SIGKILL)
        if s.proc is not None:
            s.proc.wait()
            for r in s.readers:
                r.join(timeout=1.0)
    log("stopped")
    return 0


def main(argv: list[str]) -> int:
    procfile = Path(argv[1] if len(argv) > 1 else "Procfile")
    return run(read_procfile(procfile))


if __name__ == "__main__":
    sys.exit(main(sys.argv))
