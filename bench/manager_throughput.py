"""Throughput with 1, 2, 4 and 8 concurrent sessions, each with its own block_drop instance,
all through one manager (target on 2 cores: >= 1.6x one session).

Next to each figure, measured just before it, the same plays in k bare processes without any manager,
each in its own session like the workers: the ceiling the machine allows at that moment (a shared, loaded
box gives less than 2x for two). The
last column is the manager's throughput as a share of the bare processes' at the same count. (One session
through the manager waits on its round trips, so its speed-up with more sessions can exceed the bare one.)

A play (one episode) is ``reset`` with 8 random blocks, 5 ``drop`` calls at random poses and
one ``state``: 7 calls, most of the time spent in physics inside the worker.

    .venv/bin/python bench/manager_throughput.py [--seconds 6] [--sessions 1 2 4 8]
"""

from __future__ import annotations

import argparse
import os
import random
import sys
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import contextlib

from manager_common import AUTH, BenchManager


def session_loop(url: str, iid: str, seed: int, stop: threading.Event, out: list[int]) -> None:
    rng = random.Random(seed)
    calls = plays = 0
    with httpx.Client(base_url=url, timeout=60) as c:
        path = f"/instances/{iid}/call"
        while not stop.is_set():
            c.post(path, json={"command": "reset", "args": {"seed": rng.randrange(2**31), "random_blocks": 8}})
            calls += 1
            for _ in range(5):
                pos = [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.3, 0.6)]
                r = c.post(path, json={"command": "drop", "args": {"pose": {"position": pos}}})
                calls += 1
                if r.status_code not in (200, 422):
                    raise RuntimeError(r.text)
            c.post(path, json={"command": "state", "args": {}})
            calls += 1
            plays += 1
    out.extend([calls, plays])


def inprocess_plays(seconds: float, seed: int, out: object) -> None:
    """The same plays without the manager, in one process (the machine's own ceiling). Each in a session of
    its own, as the manager's workers are: with the kernel's autogroup scheduling
    (/proc/sys/kernel/sched_autogroup_enabled) the processes of one session share one slice of the CPU, so k
    bare processes in the benchmark's session got no more CPU than one on a box that others load too."""
    import tempfile

    os.setsid()

    from services.worker.scenes.block_drop import BlockDropConfig, BlockDropScene

    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as d:
        scene = BlockDropScene(BlockDropConfig(), Path(d))
        cmds = scene.commands
        plays = 0
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            scene.handle("reset", cmds["reset"][1].model_validate({"seed": rng.randrange(2**31), "random_blocks": 8}))
            for _ in range(5):
                pos = [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.3, 0.6)]
                with contextlib.suppress(Exception):
                    scene.handle("drop", cmds["drop"][1].model_validate({"pose": {"position": pos}}))
            scene.handle("state", cmds["state"][1].model_validate({}))
            plays += 1
        scene.close()
    out.put(plays)  # type: ignore[attr-defined]


def inprocess_rate(k: int, seconds: float) -> float:
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    q = ctx.Queue()
    procs = [ctx.Process(target=inprocess_plays, args=(seconds, i, q)) for i in range(k)]
    for pr in procs:
        pr.start()
    total = sum(q.get() for _ in procs)
    for pr in procs:
        pr.join()
    return total / seconds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=6.0)
    ap.add_argument("--sessions", type=int, nargs="+", default=[1, 2, 4, 8])
    args = ap.parse_args()
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, "
          f"load avg {os.getloadavg()[0]:.1f} at start")
    print(f"# command: .venv/bin/python bench/manager_throughput.py --seconds {args.seconds} "
          f"--sessions {' '.join(map(str, args.sessions))}")
    m = BenchManager()
    rows = []
    plain_one = managed_one = 0.0
    try:
        for k in args.sessions:
            load = os.getloadavg()[0]
            plain = inprocess_rate(k, args.seconds)  # the same-run ceiling: k bare processes, no manager
            calls, managed = managed_rate(m, k, args.seconds)
            plain_one, managed_one = plain_one or plain, managed_one or managed
            rows.append((k, load, plain, plain / plain_one, calls, managed, managed / managed_one))
            print(f"{k} session(s): manager {managed:6.2f} plays/s ({calls:6.1f} calls/s) speed-up "
                  f"{managed / managed_one:.2f}x | bare processes {plain:6.2f} plays/s, "
                  f"ceiling {plain / plain_one:.2f}x "
                  f"| load {load:.1f}", flush=True)
    finally:
        m.close()
    print("\n| sessions | load avg | bare processes plays/s | ceiling (bare speed-up) | manager calls/s | "
          "manager plays/s | manager speed-up | manager / bare plays/s |")
    print("|---|---|---|---|---|---|---|---|")
    for k, load, plain, ceil, calls, managed, speed in rows:
        print(f"| {k} | {load:.1f} | {plain:.2f} | {ceil:.2f}x | {calls:.1f} | {managed:.2f} | {speed:.2f}x | "
              f"{managed / plain * 100:.0f}% |")


def managed_rate(m: BenchManager, k: int, seconds: float) -> tuple[float, float]:
    """``(calls/s, plays/s)`` of ``k`` concurrent sessions, each a thread with its own client and instance."""
    ids = [m.start(f"bench-tp-{k}-{i}")["id"] for i in range(k)]
    stop = threading.Event()
    outs: list[list[int]] = [[] for _ in ids]
    threads = [threading.Thread(target=session_loop, args=(m.url, iid, i, stop, outs[i])) for i, iid in enumerate(ids)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    time.sleep(seconds)
    stop.set()
    for t in threads:
        t.join()
    dt = time.perf_counter() - t0
    m.client.delete("/instances", headers=AUTH)
    return sum(o[0] for o in outs) / dt, sum(o[1] for o in outs) / dt


if __name__ == "__main__":
    main()
