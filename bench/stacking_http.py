"""Benchmark: one block_stacking action through HTTP (a real instance manager and worker process), against
the time the scene itself spent; the difference is the HTTP + IPC share of the action.

The client is the agent's own ``HttpBackend`` (``agent/envs/backends.py``: httpx, keep-alive, the generation
on every call), timed around ``call("act", ...)``. Two action mixes, episodes of 20 actions with a reset
between them:

- uniform random actions in [-1, 1]^6, what random pre-collection sends (most collide at P1 and end
  there), with the P1-collided ones also on their own,
- drops: actions whose TCP points straight down above the play field, found by IK
  (``stacking_act.drop_actions``); every one is planned and dropped.

Shares: of the mean (mean overhead / mean round trip), of the p50 action (p50 overhead / p50 round trip),
and the median of each action's own share.

``--fixed-cost N`` then times N repeats of one P1-collided action (it changes nothing in the world: a
constant reply) with several clients on the same manager, interleaved: the fixed cost of a collision.
``--compare-router`` adds a second manager with ``DEEPBUILDER_MANAGER_FAST_CALL=false`` (FastAPI's router),
its episodes interleaved with the default one's.

    .venv/bin/python bench/stacking_http.py [--episodes 10] [--fixed-cost 400] [--compare-router]
"""

from __future__ import annotations

import argparse
import http.client
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import orjson

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from manager_common import TOKEN, BenchManager
from stacking_act import drop_actions  # a sibling script: run these as `python bench/<name>.py`

from agent.envs.backends import HttpBackend


def run(backend: HttpBackend, episodes: list[list[list[float]]], seed: int) -> tuple[list[float], list[dict]]:
    rtt, infos = [], []
    for e, actions in enumerate(episodes):
        backend.call("reset", {"seed": seed + e})
        for a in actions:
            t0 = time.perf_counter()
            info = backend.call("act", {"action": a})
            rtt.append(time.perf_counter() - t0)
            infos.append(info)
    return rtt, infos


def report(name: str, rtt_s: list[float], infos: list[dict]) -> list[str]:
    rtt = np.array(rtt_s) * 1e3
    scene = np.array([i["time_s"]["total"] for i in infos]) * 1e3
    over = rtt - scene
    collided = np.array([i["collision"] != "none" for i in infos])
    lines = [f"### {name}: {len(rtt)} actions ({collided.sum()} collided at P1)",
             "| ms | p50 | p90 | mean |", "|---|---|---|---|",
             f"| HTTP round trip | {np.median(rtt):.2f} | {np.percentile(rtt, 90):.2f} | {rtt.mean():.2f} |",
             f"| inside the scene | {np.median(scene):.2f} | {np.percentile(scene, 90):.2f} | {scene.mean():.2f} |",
             f"| HTTP + IPC overhead | {np.median(over):.2f} | {np.percentile(over, 90):.2f} | {over.mean():.2f} |"]
    if 0 < collided.sum() < len(rtt):
        c = over[collided]
        lines.append(f"| overhead, P1-collided actions only | {np.median(c):.2f} | {np.percentile(c, 90):.2f} | "
                     f"{c.mean():.2f} |")
    lines += [f"HTTP share: of the mean {over.mean() / rtt.mean() * 100:.1f}%; of the p50 action "
              f"{np.median(over) / np.median(rtt) * 100:.1f}%; median of the per-action shares "
              f"{np.median(over / rtt) * 100:.1f}%", ""]
    return lines


def fixed_cost(m: BenchManager, backend: HttpBackend, n: int, seed: int) -> list[str]:
    """Repeats of one P1-collided action through several clients on one manager, interleaved in rounds."""
    rng = np.random.default_rng(seed)
    backend.call("reset", {"seed": seed})
    while True:
        action = rng.uniform(-1, 1, 6).tolist()
        if backend.call("act", {"action": action})["collision"] != "none":
            break
    path = f"/instances/{backend.instance_id}/call"
    body = {"command": "act", "args": {"action": action}, "generation": backend.generation, "timeout_s": 60.0}
    raw = orjson.dumps(body)
    lease = {"content-type": "application/json", "X-Deepbuilder-Lease": backend.lease or ""}
    hx = httpx.Client(base_url=m.url, timeout=60)
    hc = http.client.HTTPConnection("127.0.0.1", m.port, timeout=60)
    scene: list[float] = []
    reply_bytes: list[int] = []

    def via_backend() -> None:
        scene.append(backend.call("act", {"action": action})["time_s"]["total"])

    def via_httpx_orjson() -> None:
        r = hx.post(path, content=raw, headers=lease)
        reply_bytes.append(len(r.content))
        orjson.loads(r.content)

    def via_http_client() -> None:
        hc.request("POST", path, body=raw, headers=lease)  # one send()
        orjson.loads(hc.getresponse().read())

    ping = {"command": "_none", "args": {}}

    def unknown_command() -> None:  # the manager answers 404 itself: no worker hop, a small reply
        hx.post(path, json=ping, headers=lease)

    clients: dict[str, Callable[[], Any]] = {
        "HttpBackend (httpx, json=, resp.json())": via_backend,
        "httpx, orjson body and decode": via_httpx_orjson,
        "http.client, orjson (headers + body in one send)": via_http_client,
        "httpx, unknown command (manager only, 404)": unknown_command,
    }
    times: dict[str, list[float]] = {k: [] for k in clients}
    rounds = 4
    for _ in range(rounds):
        for name, fn in clients.items():
            for _ in range(20):
                fn()
            for _ in range(max(1, n // rounds)):
                t = time.perf_counter()
                fn()
                times[name].append(time.perf_counter() - t)
    hx.close()
    hc.close()
    sc = statistics.median(scene) * 1e3
    lines = [f"### fixed cost of a P1-collided act: {n} repeats per client, {rounds} interleaved rounds",
             f"reply body {statistics.median(reply_bytes):.0f} bytes; scene time p50 {sc:.3f} ms",
             "| client | round trip p50 ms | p50 minus scene ms | mean ms |", "|---|---|---|---|"]
    for name, ts in times.items():
        p50 = statistics.median(ts) * 1e3
        minus = f"{p50 - sc:.3f}" if "unknown" not in name else "-"
        lines.append(f"| {name} | {p50:.3f} | {minus} | {statistics.fmean(ts) * 1e3:.3f} |")
    return [*lines, ""]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10, help="random-action episodes (drops: half as many)")
    ap.add_argument("--fixed-cost", type=int, default=400, help="repeats per client of one collided act (0: off)")
    ap.add_argument("--compare-router", action="store_true", help="also FastAPI's router (fast_call=false)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    random_eps = [rng.uniform(-1, 1, (20, 6)).tolist() for _ in range(args.episodes)]
    drop_eps = [drop_actions(20, rng) for _ in range(max(1, args.episodes // 2))]
    flags = " --compare-router" if args.compare_router else ""
    out = [f"command: .venv/bin/python bench/stacking_http.py --episodes {args.episodes} "
           f"--fixed-cost {args.fixed_cost} --seed {args.seed}{flags}",
           f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, "
           f"load avg {os.getloadavg()[0]:.1f} at start", ""]
    managers = {"fast call path (default)": {}}
    if args.compare_router:
        managers["FastAPI router (fast_call=false)"] = {"fast_call": "false"}
    started: dict[str, tuple[BenchManager, HttpBackend]] = {}
    try:
        for name, settings in managers.items():
            m = BenchManager(**settings)
            backend = HttpBackend(manager_url=m.url, session="bench", scene="block_stacking", token=TOKEN)
            started[name] = (m, backend)
            backend.open()
        for label, eps, seed in (("uniform random actions", random_eps, args.seed),
                                 ("drops over the play field", drop_eps, args.seed + 1000)):
            got: dict[str, tuple[list[float], list[dict]]] = {name: ([], []) for name in managers}
            for e, ep in enumerate(eps):  # interleaved: episode e on every manager before episode e + 1
                for name in managers:
                    rtt, infos = run(started[name][1], [ep], seed + e)
                    got[name][0].extend(rtt)
                    got[name][1].extend(infos)
            for name in managers:
                out += report(f"{label}, {name}", *got[name])
        if args.fixed_cost:
            m, backend = started["fast call path (default)"]
            out += fixed_cost(m, backend, args.fixed_cost, args.seed + 2000)
        out.append(f"load avg {os.getloadavg()[0]:.1f} at the end")
    finally:
        for m, backend in started.values():
            backend.close()
            m.close()
    print("\n".join(out))


if __name__ == "__main__":
    main()
