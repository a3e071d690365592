"""Throughput with 1, 2, 4 and 8 concurrent sessions, each with its own instance, all through one manager
(target on 2 cores: >= 1.6x one session), on ``block_stacking`` plays by default (or ``block_drop``).

A ``block_stacking`` play is what a run sends: ``reset`` and 20 ``act`` calls. Two action mixes:

- ``random``: every action uniformly random in [-1, 1]^6 (random pre-collection; most collide at P1 and
  end there in about a millisecond),
- ``drop``: actions whose TCP points straight down above the play field (0.96 m x 0.96 m around (-0.70, 0.0)
  on the table), found by IK (``stacking_act.drop_actions``), drawn from a pool computed once before the
  timing: every one is planned (P2) and dropped, so the physics dominates.

A ``block_drop`` play (``--scene block_drop``) is the old one: ``reset`` with 8 random blocks, 5 ``drop``
calls at random poses and one ``state``.

Work, not a time window: every configuration runs the same fixed list of ``--plays`` plays (the same seeds and
actions for every session count and for the bare processes), its sessions taking the next play from the list
as they finish one; plays/s = plays / wall time until the last is done. (A time window is biased here: about 1
in 100 random actions meets a blocked straight path whose plan runs into the planner's 3 s guard, so a window
that reaches such an action runs at a fraction of the rate of one that does not.)

Next to each figure, measured just before it, the same plays in k bare processes without any manager,
each in its own session like the workers: the ceiling the machine allows at that moment (a shared, loaded
box gives less than 2x for two). The last column is the manager's throughput as a share of the bare
processes' at the same count. (One session through the manager waits on its round trips, so its speed-up
with more sessions can exceed the bare one.)

    .venv/bin/python bench/manager_throughput.py [--plays 24] [--sessions 1 2 4 8] [--mix random drop]
        [--scene block_stacking|block_drop] [--drop-pool 60]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from manager_common import AUTH, BenchManager

from simulation.worker.scenes import BUILTIN_SCENES, load_scene_class

ACTS_PER_PLAY = 20
Call = tuple[str, dict[str, Any]]


def play_list(scene: str, mix: str, n: int, seed: int, pool: list[list[float]]) -> list[list[Call]]:
    """``n`` plays, each a list of ``(command, args)``."""
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        if scene == "block_drop":
            play: list[Call] = [("reset", {"seed": rng.randrange(2**31), "random_blocks": 8})]
            for _ in range(5):
                pos = [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.3, 0.6)]
                play.append(("drop", {"pose": {"position": pos}}))
            play.append(("state", {}))
        else:
            play = [("reset", {"seed": rng.randrange(2**31)})]
            for _ in range(ACTS_PER_PLAY):
                a = [rng.uniform(-1, 1) for _ in range(6)] if mix == "random" else pool[rng.randrange(len(pool))]
                play.append(("act", {"action": a}))
        out.append(play)
    return out


def session_loop(url: str, iid: str, work: list[list[Call]], take: Callable[[], int],
                 start: threading.Barrier) -> None:
    with httpx.Client(base_url=url, timeout=60, headers=AUTH) as c:
        path = f"/instances/{iid}/call"
        start.wait()
        while (i := take()) < len(work):
            for cmd, args in work[i]:
                r = c.post(path, json={"command": cmd, "args": args})
                if r.status_code not in (200, 422):  # block_drop: a pose inside a block is a 422
                    raise RuntimeError(r.text)


def bare_plays(scene_name: str, work: list[list[Call]], counter: Any, ready: Any, go: Any) -> None:
    """The same plays without the manager, in one process (the machine's own ceiling). Each in a session of
    its own, as the manager's workers are: with the kernel's autogroup scheduling
    (/proc/sys/kernel/sched_autogroup_enabled) the processes of one session share one slice of the CPU, so k
    bare processes in the benchmark's session got no more CPU than one on a box that others load too."""
    import tempfile

    os.setsid()
    cls = load_scene_class(BUILTIN_SCENES[scene_name])
    with tempfile.TemporaryDirectory() as d:
        scene = cls(cls.Config(), Path(d))
        cmds = scene.commands
        ready.release()
        go.wait()
        while True:
            with counter.get_lock():
                i = counter.value
                counter.value += 1
            if i >= len(work):
                break
            for cmd, args in work[i]:
                with contextlib.suppress(Exception):  # block_drop: a pose inside a block is refused
                    scene.handle(cmd, cmds[cmd][1].model_validate(args))
        scene.close()


def bare_rate(scene: str, work: list[list[Call]], k: int) -> float:
    """Plays/s of ``k`` bare processes over ``work`` (each builds its scene first; the clock starts after)."""
    import multiprocessing as mp

    ctx = mp.get_context("fork")
    counter, ready, go = ctx.Value("i", 0), ctx.Semaphore(0), ctx.Event()
    procs = [ctx.Process(target=bare_plays, args=(scene, work, counter, ready, go)) for _ in range(k)]
    for pr in procs:
        pr.start()
    for _ in procs:
        ready.acquire()
    t0 = time.perf_counter()
    go.set()
    for pr in procs:
        pr.join()
    return len(work) / (time.perf_counter() - t0)


def managed_rate(m: BenchManager, ids: list[str], work: list[list[Call]]) -> tuple[float, float]:
    """``(calls/s, plays/s)`` of concurrent sessions over ``work``, each a thread with its own client and
    instance."""
    lock = threading.Lock()
    nxt = [0]

    def take() -> int:
        with lock:
            nxt[0] += 1
            return nxt[0] - 1

    start = threading.Barrier(len(ids) + 1)
    threads = [threading.Thread(target=session_loop, args=(m.url, iid, work, take, start)) for iid in ids]
    for t in threads:
        t.start()
    start.wait()
    t0 = time.perf_counter()
    for t in threads:
        t.join()
    dt = time.perf_counter() - t0
    return sum(map(len, work)) / dt, len(work) / dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--plays", type=int, default=24, help="plays per configuration (the same list for each)")
    ap.add_argument("--sessions", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--scene", default="block_stacking", choices=["block_stacking", "block_drop"])
    ap.add_argument("--mix", nargs="+", default=["random", "drop"], choices=["random", "drop"],
                    help="block_stacking action mixes (ignored for block_drop)")
    ap.add_argument("--drop-pool", type=int, default=60, help="drop actions found by IK before the timing")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    mixes = ["-"] if args.scene == "block_drop" else args.mix
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, "
          f"load avg {os.getloadavg()[0]:.1f} at start")
    print(f"# command: .venv/bin/python bench/manager_throughput.py --plays {args.plays} "
          f"--sessions {' '.join(map(str, args.sessions))} --scene {args.scene}"
          + (f" --mix {' '.join(mixes)} --drop-pool {args.drop_pool}" if args.scene == "block_stacking" else ""))
    pool: list[list[float]] = []
    if "drop" in mixes:
        from stacking_act import drop_actions

        t = time.perf_counter()
        pool = drop_actions(args.drop_pool, np.random.default_rng(args.seed))
        print(f"# {len(pool)} drop actions found by IK in {time.perf_counter() - t:.1f} s", flush=True)
    load_scene_class(BUILTIN_SCENES[args.scene])  # imported once, before the bare processes fork
    m = BenchManager()
    rows: dict[str, list[tuple[int, float, float, float, float, float, float]]] = {mix: [] for mix in mixes}
    try:
        for k in args.sessions:
            ids = [m.start(f"bench-tp-{k}-{i}", scene=args.scene)["id"] for i in range(k)]
            for mix in mixes:
                load = os.getloadavg()[0]
                work = play_list(args.scene, mix, args.plays, args.seed + 1, pool)
                plain = bare_rate(args.scene, work, k)  # the same-run ceiling: k bare processes, no manager
                calls, managed = managed_rate(m, ids, work)
                first = rows[mix][0] if rows[mix] else (k, load, plain, 1.0, calls, managed, 1.0)
                rows[mix].append((k, load, plain, plain / first[2], calls, managed, managed / first[5]))
                print(f"{args.scene} {mix}: {k} session(s): manager {managed:6.2f} plays/s ({calls:6.1f} calls/s) "
                      f"speed-up {managed / first[5]:.2f}x | bare processes {plain:6.2f} plays/s, ceiling "
                      f"{plain / first[2]:.2f}x | load {load:.1f}", flush=True)
            m.client.delete("/instances", headers=AUTH)
    finally:
        m.close()
    for mix, mix_rows in rows.items():
        print(f"\n{args.scene}" + (f", {mix} actions" if mix != "-" else "") + f": {args.plays} plays of "
              f"{7 if args.scene == 'block_drop' else 1 + ACTS_PER_PLAY} calls per configuration")
        print("| sessions | load avg | bare processes plays/s | ceiling (bare speed-up) | manager calls/s | "
              "manager plays/s | manager speed-up | manager / bare plays/s |")
        print("|---|---|---|---|---|---|---|---|")
        for k, load, plain, ceil, calls, managed, speed in mix_rows:
            print(f"| {k} | {load:.1f} | {plain:.2f} | {ceil:.2f}x | {calls:.1f} | {managed:.2f} | {speed:.2f}x | "
                  f"{managed / plain * 100:.0f}% |")


if __name__ == "__main__":
    main()
