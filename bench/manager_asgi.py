"""The manager's own cost per call, without sockets on the HTTP side: its ASGI app driven directly (uvloop)
with a real block_drop worker behind it, the fast call path against FastAPI's router (interleaved rounds),
and the worker hop alone. ``--profile`` prints a cProfile of the fast path.

    .venv/bin/python bench/manager_asgi.py [--command ping|state] [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import orjson
import uvloop

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from instance_manager.api import fast_call
from instance_manager.config import Settings
from instance_manager.main import create_app

FAST = fast_call.CallFastPath.__call__


async def _router_only(self: fast_call.CallFastPath, scope: Any, receive: Any, send: Any) -> None:
    await self.app(scope, receive, send)


def p50(samples: list[float]) -> float:
    return sorted(samples)[len(samples) // 2] * 1e3


async def run(command: str, rounds: int, per_round: int, profile: bool) -> None:
    app = create_app(Settings(data_dir=Path(tempfile.mkdtemp(prefix="deepbuilder-bench-")), token="t"))
    async with app.router.lifespan_context(app):
        inst, _ = await app.state.supervisor.create("bench", "block_drop", {})
        body = orjson.dumps({"command": command, "args": {}})
        path = f"/instances/{inst.id}/call"
        scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": "POST",
                 "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": b"", "root_path": "",
                 "headers": [(b"host", b"bench"), (b"content-type", b"application/json"),
                             (b"content-length", str(len(body)).encode())],
                 "client": ("127.0.0.1", 1), "server": ("127.0.0.1", 8000), "state": {}}

        async def receive() -> dict[str, Any]:
            return {"type": "http.request", "body": body, "more_body": False}

        async def send(message: dict[str, Any]) -> None:
            return None

        times: dict[str, list[float]] = {"fast call path": [], "FastAPI router": []}
        for _ in range(rounds):
            for name, fn in (("fast call path", FAST), ("FastAPI router", _router_only)):
                fast_call.CallFastPath.__call__ = fn  # type: ignore[method-assign]
                for i in range(per_round):
                    t = time.perf_counter()
                    await app(dict(scope), receive, send)
                    if i >= per_round // 10:
                        times[name].append(time.perf_counter() - t)
        fast_call.CallFastPath.__call__ = FAST  # type: ignore[method-assign]
        hop = []
        assert inst.conn is not None
        for _ in range(rounds * per_round):
            t = time.perf_counter()
            await inst.conn.request(command, {}, timeout=10)
            hop.append(time.perf_counter() - t)
        for name, samples in times.items():
            print(f"ASGI app, {name}, {command}: p50 {p50(samples):.3f} ms")
        print(f"worker hop alone (socketpair round trip), {command}: p50 {p50(hop):.3f} ms")
        if profile:
            prof = cProfile.Profile()
            prof.enable()
            for _ in range(per_round):
                await app(dict(scope), receive, send)
            prof.disable()
            pstats.Stats(prof).sort_stats("tottime").print_stats(20)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--command", default="ping", choices=["ping", "state"])
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--per-round", type=int, default=400)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, "
          f"load avg {os.getloadavg()[0]:.1f}")
    print(f"# command: .venv/bin/python bench/manager_asgi.py --command {args.command}")
    uvloop.run(run(args.command, args.rounds, args.per_round, args.profile))


if __name__ == "__main__":
    main()
