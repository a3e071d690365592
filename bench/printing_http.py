"""Benchmark: the ``printing`` scene (case B) through HTTP -- a real instance manager and worker processes.

The client is the agent's own ``HttpBackend``, timed around ``call("act", ...)``; every figure includes P1, P2,
printability, tool path, union, deformation, the SDF and its encoding (the scene's defaults: ``ninjaflex``,
``cp4``; ``--encoder`` and ``--material`` change them). Measured:

1. printable actions: columns printed on the initial blocks (each action 1 cm into the top of the last segment,
   found by closed-form IK), p50 / p90 of the round trip and of each stage inside the scene;
2. colliding actions (P1 ends them), from the uniform random mix;
3. a 30-action episode of uniform random actions, and one of 30 printable actions (wall time);
4. throughput: ``--sessions`` sessions of uniform random actions side by side (one thread each), actions per
   second and the minutes that 20,000 random actions take at that rate.

    .venv/bin/python bench/printing_http.py [--prints 60] [--random 600] [--sessions 2] [--encoder cp4]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from manager_common import TOKEN, BenchManager

from agent.envs.backends import HttpBackend
from simulation.sim.printing_cell import action_at
from simulation.worker.scenes.printing_spec import PrintingConfig


def backend(m: BenchManager, session: str, config: dict[str, Any]) -> HttpBackend:
    b = HttpBackend(manager_url=m.url, session=session, scene="printing", config=config, token=TOKEN, timeout_s=120)
    b.open()
    return b


def columns(b: HttpBackend, cfg: PrintingConfig, n: int, seed: int) -> tuple[list[float], list[dict]]:
    """``n`` printable actions: columns on the initial blocks, a new episode when a column stops printing."""
    rtt, infos = [], []
    episode = 0
    while len(rtt) < n:
        start = b.call("reset", {"seed": seed + episode})
        episode += 1
        for block in start["blocks"]:
            x, y, _ = block["position"]
            top = block["size"][2]
            for _ in range(8):
                try:
                    a = action_at(cfg, x, y, top + cfg.segment_size[2] / 2 - 0.01)
                except ValueError:  # the column grew out of the action's range
                    break
                t0 = time.perf_counter()
                info = b.call("act", {"action": a})
                dt = time.perf_counter() - t0
                if not info["printable"]:
                    break
                rtt.append(dt)
                infos.append(info)
                top = info["height_after"]
                if len(rtt) == n:
                    return rtt, infos
    return rtt, infos


def random_actions(b: HttpBackend, n: int, seed: int, episodes_out: list[float] | None = None
                   ) -> tuple[list[float], list[dict]]:
    rng = np.random.default_rng(seed)
    rtt, infos = [], []
    t_ep = 0.0
    for k in range(n):
        if k % 30 == 0:
            if k and episodes_out is not None:
                episodes_out.append(time.perf_counter() - t_ep)
            b.call("reset", {"seed": seed + k})
            t_ep = time.perf_counter()
        t0 = time.perf_counter()
        infos.append(b.call("act", {"action": rng.uniform(-1, 1, 7).tolist()}))
        rtt.append(time.perf_counter() - t0)
    return rtt, infos


def stats(ms: np.ndarray) -> str:
    return f"{np.median(ms):7.2f} {np.percentile(ms, 90):7.2f} {ms.mean():7.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--prints", type=int, default=60, help="printable actions")
    ap.add_argument("--random", type=int, default=600, help="random actions per session (throughput)")
    ap.add_argument("--sessions", type=int, default=2)
    ap.add_argument("--encoder", default="cp4")
    ap.add_argument("--material", default="ninjaflex")
    ap.add_argument("--mode", default="joints", choices=["joints", "pose"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    config = {"encoder": args.encoder, "material": args.material, "action_mode": args.mode}
    cfg = PrintingConfig(**config)
    m = BenchManager()
    try:
        b = backend(m, "bench-print", config)
        rtt, infos = columns(b, cfg, args.prints, args.seed)
        ms = np.array(rtt) * 1e3
        print(f"## printing through HTTP: encoder {args.encoder}, material {args.material}, mode {args.mode}")
        print(f"\n### {len(ms)} printable actions (segments 1-8 of a column)  p50 / p90 / mean, ms")
        print(f"{'HTTP round trip':<26} {stats(ms)}")
        for stage in infos[0]["time_s"]:
            print(f"{'  ' + stage:<26} {stats(np.array([i['time_s'][stage] for i in infos]) * 1e3)}")
        print(f"{'  HTTP + IPC overhead':<26} {stats(ms - np.array([i['time_s']['total'] for i in infos]) * 1e3)}")
        print(f"segments per column p50 {np.median([i['segment_count'] for i in infos]):.0f}; mean displacement "
              f"p50 {np.median([i['displacement_mean'] for i in infos]) * 1e3:.2f} mm")
        episodes: list[float] = []
        rtt_r, infos_r = random_actions(b, max(60, args.random // 2), args.seed + 7, episodes)
        ms_r = np.array(rtt_r) * 1e3
        collided = np.array([i["collision"] not in ("none", None) for i in infos_r])
        printed = np.array([bool(i["printable"]) for i in infos_r])
        print(f"\n### {len(ms_r)} uniform random actions ({collided.mean():.0%} collided at P1, "
              f"{printed.mean():.1%} printed)  p50 / p90 / mean, ms")
        print(f"{'all':<26} {stats(ms_r)}")
        print(f"{'colliding':<26} {stats(ms_r[collided])}")
        if (~collided).any():
            print(f"{'free (planned)':<26} {stats(ms_r[~collided])}")
        print(f"\n### 30-action episodes: random p50 {np.median(episodes):.2f} s over {len(episodes)}; "
              f"30 printable actions (from the columns' mean) {30 * ms.mean() / 1e3:.2f} s")
        b.close()
        # throughput: sessions side by side
        backs = [backend(m, f"bench-tp-{k}", config) for k in range(args.sessions)]
        done = [0] * args.sessions

        def work(k: int) -> None:
            random_actions(backs[k], args.random, 1000 * k + args.seed)
            done[k] = args.random

        t0 = time.perf_counter()
        threads = [threading.Thread(target=work, args=(k,)) for k in range(args.sessions)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.perf_counter() - t0
        rate = sum(done) / wall
        print(f"\n### throughput, {args.sessions} sessions of random actions: {sum(done)} actions in {wall:.1f} s = "
              f"{rate:.1f} actions/s -> 20,000 random actions in {20000 / rate / 60:.1f} min")
        for bk in backs:
            bk.close()
    finally:
        m.close()
    print("\ncommand: .venv/bin/python bench/printing_http.py " + " ".join(sys.argv[1:]))


if __name__ == "__main__":
    main()
