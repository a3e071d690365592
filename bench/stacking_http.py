"""Benchmark: one block_stacking action through HTTP (a real instance manager and worker process), against
the time the scene itself spent; the difference is the HTTP + IPC share.

    .venv/bin/python bench/stacking_http.py [--episodes 10]
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np
from stacking_act import drop_actions  # a sibling script: run these as `python bench/<name>.py`

ROOT = Path(__file__).resolve().parents[1]


def start_manager(data: Path) -> tuple[subprocess.Popen[bytes], str]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    env = {**os.environ, "PYTHONPATH": str(ROOT), "DEEPBUILDER_MANAGER_PORT": str(port),
           "DEEPBUILDER_MANAGER_DATA_DIR": str(data), "DEEPBUILDER_LOG_LEVEL": "WARNING"}
    log = open(data / "manager.log", "ab")  # noqa: SIM115 - lives as long as the process
    proc = subprocess.Popen([sys.executable, "-m", "instance_manager"], cwd=ROOT, env=env, stdout=log, stderr=log,
                            start_new_session=True)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            if httpx.get(url + "/healthz").status_code == 200:
                return proc, url
        except httpx.TransportError:
            time.sleep(0.1)
    raise RuntimeError("manager did not start: " + (data / "manager.log").read_text()[-2000:])


def run(client: httpx.Client, inst: str, episodes: list[list[list[float]]], seed: int) -> tuple[np.ndarray, list]:
    rtt, infos = [], []
    for e, actions in enumerate(episodes):
        client.post(f"/instances/{inst}/call", json={"command": "reset", "args": {"seed": seed + e}})
        for a in actions:
            t0 = time.perf_counter()
            r = client.post(f"/instances/{inst}/call", json={"command": "act", "args": {"action": a}})
            rtt.append(time.perf_counter() - t0)
            infos.append(r.json()["content"])
    return np.array(rtt) * 1e3, infos


def report(name: str, rtt: np.ndarray, infos: list[dict]) -> list[str]:
    scene = np.array([i["time_s"]["total"] for i in infos]) * 1e3
    over = rtt - scene
    return [f"### {name}: {len(rtt)} actions",
            "| ms | p50 | p90 | mean |", "|---|---|---|---|",
            f"| HTTP round trip | {np.median(rtt):.2f} | {np.percentile(rtt, 90):.2f} | {rtt.mean():.2f} |",
            f"| inside the scene | {np.median(scene):.2f} | {np.percentile(scene, 90):.2f} | {scene.mean():.2f} |",
            f"| HTTP + IPC overhead | {np.median(over):.2f} | {np.percentile(over, 90):.2f} | {over.mean():.2f} |",
            f"HTTP share of the mean round trip: {over.mean() / rtt.mean() * 100:.1f}%; of the p50 action: "
            f"{np.median(over) / np.median(rtt) * 100:.1f}%", ""]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    data = Path(tempfile.mkdtemp())
    proc, url = start_manager(data)
    out = [f"command: {' '.join([Path(sys.executable).name, *sys.argv])}", ""]
    try:
        with httpx.Client(base_url=url, timeout=60) as client:
            inst = client.post("/instances", json={"session": "bench", "scene": "block_stacking"}).json()["id"]
            random_eps = [rng.uniform(-1, 1, (20, 6)).tolist() for _ in range(args.episodes)]
            out += report("uniform random actions", *run(client, inst, random_eps, args.seed))
            drop_eps = [drop_actions(20, rng) for _ in range(max(1, args.episodes // 2))]
            out += report("drops over the play field", *run(client, inst, drop_eps, args.seed + 1000))
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(15)
    print("\n".join(out))


if __name__ == "__main__":
    main()
