"""Printability + tool path for a 30-segment state: in-process and through HTTP (targets 20 / 25 ms p50).

Run: .venv/bin/python bench/geometry_print.py [--n 200]
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geometry_service.lib.candidate import Candidate  # noqa: E402
from geometry_service.lib.printability import evaluate  # noqa: E402
from geometry_service.lib.scenarios import grow_state, random_supported_candidate  # noqa: E402
from geometry_service.lib.toolpath import plan  # noqa: E402


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=200)
    args = ap.parse_args()
    state = grow_state(np.random.default_rng(1), segments=30)
    v, f = state.mesh()
    print(f"state: 30 segments on 3 blocks, {len(v)} vertices, {len(f)} triangles")
    rng = np.random.default_rng(2)
    cands: list[Candidate] = []
    while len(cands) < args.n:
        c = random_supported_candidate(rng, state)
        if evaluate(state.solid, c).printable:
            cands.append(c)
    times, eval_times, layers, points = [], [], [], []
    for c in cands:
        t0 = time.perf_counter()
        r = evaluate(state.solid, c)
        t1 = time.perf_counter()
        p = plan(r)
        t2 = time.perf_counter()
        times.append(t2 - t0)
        eval_times.append(t1 - t0)
        layers.append(p.layer_count)
        points.append(len(p.positions))
    print(f"in-process printability + tool path, {args.n} printable candidates: p50 {pct(times, 50):.2f} ms, "
          f"p90 {pct(times, 90):.2f} ms (printability alone p50 {pct(eval_times, 50):.2f} ms); "
          f"{statistics.median(layers):.0f} layers, {statistics.median(points):.0f} waypoints median")
    # the state mesh travels with every request: the state solid is built anew from JSON each time
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, "DEEPBUILDER_GEOMETRY_PORT": str(port), "DEEPBUILDER_LOG_LEVEL": "WARNING"}
    proc = subprocess.Popen([sys.executable, "-m", "geometry_service"], cwd=ROOT, env=env)
    try:
        client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=30)
        for _ in range(300):
            try:
                client.get("/healthz")
                break
            except httpx.TransportError:
                time.sleep(0.1)
        for label, fresh in (("same state each request (cache hit)", False),
                             ("a new state each request (cache miss)", True)):
            http_times = []
            for i, c in enumerate(cands):
                verts = v + (i + 1) * 1e-9 if fresh else v  # other bytes, same geometry: defeats the cache
                body = {"state": {"vertices": verts.tolist(), "faces": f.tolist()},
                        "pose": {"position": c.position.tolist(), "quaternion": c.quaternion.tolist()},
                        "rotation": c.rotation, "include_segment": False}
                t0 = time.perf_counter()
                resp = client.post("/toolpath", json=body)
                out = resp.json()
                http_times.append(time.perf_counter() - t0)
                assert resp.status_code == 200 and out["printable"], resp.text
                if i == 0 and not fresh:
                    print(f"request body {len(resp.request.content) / 1e3:.0f} kB, "
                          f"answer {len(resp.content) / 1e3:.0f} kB")
            print(f"HTTP POST /toolpath, {label}, {args.n} printable candidates (incl. client encode/decode): "
                  f"p50 {pct(http_times, 50):.2f} ms, p90 {pct(http_times, 90):.2f} ms")
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    print(f"command: .venv/bin/python bench/geometry_print.py --n {args.n}")


if __name__ == "__main__":
    main()
