"""Time from ``POST /instances`` to RUNNING (target <= 1.5 s; the original waited a fixed 15 s) and
RSS of the manager and of an idle block_drop worker with pybullet loaded (target <= 150 MB).

    .venv/bin/python bench/manager_startup.py [--n 8]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from manager_common import AUTH, BenchManager


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=8)
    n = ap.parse_args().n
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, n={n}")
    print(f"# command: .venv/bin/python bench/manager_startup.py --n {n}")
    m = BenchManager()
    try:
        mgr = psutil.Process(m.proc.pid)
        print(f"manager RSS idle (no instance, scenes not yet imported): {mgr.memory_info().rss / 2**20:.1f} MB")
        times = []
        for k in range(n):
            t = time.perf_counter()
            info = m.start(f"bench-start-{k}")
            times.append(time.perf_counter() - t)
            assert info["state"] == "RUNNING"
            m.client.delete(f"/instances/{info['id']}", headers=AUTH)
        print(f"POST /instances -> RUNNING (block_drop): median {statistics.median(times):.3f} s, "
              f"min {min(times):.3f} s, max {max(times):.3f} s")
        t = time.perf_counter()
        r = m.client.post(f"/instances/{m.start('bench-rss')['id']}/restart", headers=AUTH)
        took = time.perf_counter() - t
        print(f"POST /instances/{{id}}/restart -> RUNNING: {took:.3f} s (gen {r.json()['generation']})")
        iid = r.json()["id"]
        m.client.post(f"/instances/{iid}/call", json={"command": "reset", "args": {"seed": 1, "random_blocks": 20}})
        m.client.post(f"/instances/{iid}/call", json={"command": "screenshot", "args": {}})
        time.sleep(1.0)
        pid = m.client.get(f"/instances/{iid}").json()["pid"]
        w = psutil.Process(pid).memory_info()
        print(f"idle block_drop worker (20 blocks, after a screenshot): RSS {w.rss / 2**20:.1f} MB "
              f"(USS {psutil.Process(pid).memory_full_info().uss / 2**20:.1f} MB)")
        print(f"manager RSS with 1 instance: {mgr.memory_info().rss / 2**20:.1f} MB")
    finally:
        m.close()


if __name__ == "__main__":
    main()
