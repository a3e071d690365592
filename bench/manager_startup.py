"""Time from ``POST /instances`` to RUNNING (target <= 1.5 s; the original waited a fixed 15 s) and
RSS of the manager and of an idle worker (target <= 150 MB), for the ``block_stacking`` scene (case A: the
UR10 cell, its collision world and pybullet) by default, or ``block_drop``.

The worker's RSS is read right after start (RUNNING, nothing done yet) and again after one play (a reset and
20 drops over the play field, so that 20 blocks rest in the world) and a screenshot, once the worker is idle.

    .venv/bin/python bench/manager_startup.py [--n 8] [--scene block_stacking|block_drop]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from manager_common import AUTH, BenchManager


def mb(n: int) -> str:
    return f"{n / 2**20:.1f} MB"


def worker_rss(m: BenchManager, iid: str) -> str:
    pid = m.client.get(f"/instances/{iid}").json()["pid"]
    p = psutil.Process(pid)
    return f"RSS {mb(p.memory_info().rss)} (USS {mb(p.memory_full_info().uss)})"


def one_play(m: BenchManager, iid: str, scene: str) -> str:
    """A play in the worker; returns what it did."""
    path = f"/instances/{iid}/call"
    if scene == "block_drop":
        m.client.post(path, json={"command": "reset", "args": {"seed": 1, "random_blocks": 20}})
        what = "20 random blocks"
    else:
        from stacking_act import drop_actions

        m.client.post(path, json={"command": "reset", "args": {"seed": 1}})
        blocks = 0
        for a in drop_actions(20, np.random.default_rng(1)):
            r = m.client.post(path, json={"command": "act", "args": {"action": a}})
            r.raise_for_status()
            blocks = r.json()["content"]["block_count"]
        what = f"a reset and 20 drops over the play field ({blocks} blocks)"
    m.client.post(path, json={"command": "screenshot", "args": {}}).raise_for_status()
    return what + ", then a screenshot"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=8)
    ap.add_argument("--scene", default="block_stacking", choices=["block_stacking", "block_drop"])
    args = ap.parse_args()
    n, scene = args.n, args.scene
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, n={n}, "
          f"load avg {os.getloadavg()[0]:.1f} at start")
    print(f"# command: .venv/bin/python bench/manager_startup.py --n {n} --scene {scene}")
    m = BenchManager()
    try:
        mgr = psutil.Process(m.proc.pid)
        print(f"manager RSS idle (no instance, scenes not yet imported): {mb(mgr.memory_info().rss)}")
        times = []
        for k in range(n):
            t = time.perf_counter()
            info = m.start(f"bench-start-{k}", scene=scene)
            times.append(time.perf_counter() - t)
            assert info["state"] == "RUNNING"
            m.client.delete(f"/instances/{info['id']}", headers=AUTH)
        print(f"POST /instances -> RUNNING ({scene}): median {statistics.median(times):.3f} s, "
              f"min {min(times):.3f} s, max {max(times):.3f} s")
        iid = m.start("bench-rss", scene=scene)["id"]
        time.sleep(1.0)
        print(f"idle {scene} worker right after start: {worker_rss(m, iid)}")
        t = time.perf_counter()
        r = m.client.post(f"/instances/{iid}/restart", headers=AUTH)
        took = time.perf_counter() - t
        print(f"POST /instances/{{id}}/restart -> RUNNING: {took:.3f} s (gen {r.json()['generation']})")
        what = one_play(m, iid, scene)
        time.sleep(1.0)
        print(f"idle {scene} worker after {what}: {worker_rss(m, iid)}")
        print(f"manager RSS with 1 instance: {mb(mgr.memory_info().rss)}")
    finally:
        m.close()


if __name__ == "__main__":
    main()
