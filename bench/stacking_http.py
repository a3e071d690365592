"""Benchmark: one block_stacking action through HTTP (a real instance manager and worker process), against
the time the scene itself spent; the difference is the HTTP + IPC share.

Two managers in the same run, their episodes interleaved so that both see the same load on the box: the
default one (the call route answered by ``instance_manager.api.fast_call``) and one with
``DEEPBUILDER_MANAGER_FAST_CALL=false`` (FastAPI's router, as before).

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

from services.process import set_parent_death_signal

ROOT = Path(__file__).resolve().parents[1]


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when this process dies, so that a killed run leaves no manager
    (the manager then ends its workers)."""
    set_parent_death_signal(signal.SIGTERM)


def start_manager(data: Path, **settings: str) -> tuple[subprocess.Popen[bytes], str]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    env = {**os.environ, "PYTHONPATH": str(ROOT), "DEEPBUILDER_MANAGER_PORT": str(port),
           "DEEPBUILDER_MANAGER_DATA_DIR": str(data), "DEEPBUILDER_LOG_LEVEL": "WARNING",
           **{f"DEEPBUILDER_MANAGER_{k.upper()}": v for k, v in settings.items()}}
    log = open(data / "manager.log", "ab")  # noqa: SIM115 - lives as long as the process
    proc = subprocess.Popen([sys.executable, "-m", "instance_manager"], cwd=ROOT, env=env, stdout=log, stderr=log,
                            start_new_session=True, preexec_fn=_die_with_parent)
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


MANAGERS = {"fast call path (default)": {}, "FastAPI router (fast_call=false, before)": {"fast_call": "false"}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    random_eps = [rng.uniform(-1, 1, (20, 6)).tolist() for _ in range(args.episodes)]
    drop_eps = [drop_actions(20, rng) for _ in range(max(1, args.episodes // 2))]
    out = [f"command: {' '.join([Path(sys.executable).name, *sys.argv])}",
           f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, "
           f"load avg {os.getloadavg()[0]:.1f} at start", ""]
    procs, clients, insts = [], {}, {}
    try:
        for name, settings in MANAGERS.items():
            data = Path(tempfile.mkdtemp())
            proc, url = start_manager(data, **settings)
            procs.append(proc)
            clients[name] = httpx.Client(base_url=url, timeout=60)
            r = clients[name].post("/instances", json={"session": "bench", "scene": "block_stacking"})
            insts[name] = r.json()["id"]
        for label, eps, seed in (("uniform random actions", random_eps, args.seed),
                                 ("drops over the play field", drop_eps, args.seed + 1000)):
            got: dict[str, tuple[list[float], list[dict]]] = {name: ([], []) for name in MANAGERS}
            for e, ep in enumerate(eps):  # interleaved: episode e on every manager before episode e + 1
                for name in MANAGERS:
                    rtt, infos = run(clients[name], insts[name], [ep], seed + e)
                    got[name][0].extend(rtt.tolist())
                    got[name][1].extend(infos)
            for name in MANAGERS:
                out += report(f"{label}, {name}", np.array(got[name][0]), got[name][1])
    finally:
        for c in clients.values():
            c.close()
        for proc in procs:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(15)
    print("\n".join(out))


if __name__ == "__main__":
    main()
