"""Round trip of a no-op call through the manager vs the same call in-process (target: overhead
<= 1 ms p50), plus a real command (block_drop ``state``) both ways. Two managers in the same run: the
default (call route answered by ``instance_manager.api.fast_call``) and one with ``fast_call=false``
(FastAPI's router, as before), measured twice each, interleaved, so that the load on the box is shared.

    .venv/bin/python bench/manager_overhead.py [--n 2000]
"""

from __future__ import annotations

import argparse
import http.client
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import orjson

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from manager_common import AUTH, BenchManager, pct, timed

from simulation.worker.scenes.base import NoArgs
from simulation.worker.scenes.block_drop import BlockDropConfig, BlockDropScene


def show(name: str, s: list[float]) -> float:
    p50 = pct(s, 0.5) * 1e3
    print(f"{name:52s} p50 {p50:.3f} ms  p90 {pct(s, 0.9) * 1e3:.3f} ms  p99 {pct(s, 0.99) * 1e3:.3f} ms")
    return p50


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    n = ap.parse_args().n
    print(f"# {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {os.cpu_count()} CPUs, n={n}")
    print(f"# command: .venv/bin/python bench/manager_overhead.py --n {n}")
    with tempfile.TemporaryDirectory() as d:
        scene = BlockDropScene(BlockDropConfig(), Path(d))
        ping_args = NoArgs()
        scene.handle("drop", scene.commands["drop"][1].model_validate({"pose": {"position": [0, 0, 0.1]}}))

        def in_ping() -> object:
            return orjson.dumps(scene.handle("ping", NoArgs.model_validate({})), option=orjson.OPT_SERIALIZE_NUMPY)

        def in_state() -> object:
            return orjson.dumps(scene.handle("state", ping_args), option=orjson.OPT_SERIALIZE_NUMPY)

        base_ping = show("in-process ping (validate + call + orjson)", timed(in_ping, n))
        base_state = show("in-process block_drop state", timed(in_state, n))
        scene.close()

    managers = {"fast call path (default)": BenchManager(),
                "FastAPI router (fast_call=false, before)": BenchManager(fast_call="false")}
    try:
        results = {name: measure(m, n, base_ping, base_state) for name, m in managers.items()}
        again = {name: measure(m, n, base_ping, base_state, quiet=True) for name, m in managers.items()}
        print("\n| manager | ping httpx p50 | ping http.client p50 | state httpx p50 | manager-side mean |")
        print("|---|---|---|---|---|")
        for name in managers:  # the better of two interleaved rounds: the load on this box drifts
            row = [min(results[name][k], again[name][k]) for k in ("ping_httpx", "ping_raw", "state_httpx", "server")]
            print(f"| {name} | " + " | ".join(f"{v:.3f} ms" for v in row) + " |")
    finally:
        for m in managers.values():
            m.close()


def measure(m: BenchManager, n: int, base_ping: float, base_state: float, quiet: bool = False) -> dict[str, float]:
    out = show if not quiet else (lambda _name, s: pct(s, 0.5) * 1e3)
    iid = m.start(f"bench-overhead-{len(m.client.get('/instances').json()['instances'])}")["id"]
    m.client.post(f"/instances/{iid}/call", json={"command": "drop", "args": {"pose": {"position": [0, 0, 0.1]}}})
    path = f"/instances/{iid}/call"
    ping_body = orjson.dumps({"command": "ping", "args": {}})
    state_body = orjson.dumps({"command": "state", "args": {}})
    hdrs = {"content-type": "application/json", **AUTH}

    def httpx_call(body: bytes) -> Callable[[], object]:
        return lambda: orjson.loads(m.client.post(path, content=body, headers=hdrs).content)

    conn = http.client.HTTPConnection("127.0.0.1", m.port)

    def raw_call(body: bytes) -> Callable[[], object]:
        def one() -> object:
            conn.request("POST", path, body=body, headers=hdrs)
            return orjson.loads(conn.getresponse().read())
        return one

    def server_sum() -> tuple[float, float]:
        total = count = 0.0
        for line in m.client.get("/metrics").text.splitlines():
            if 'route="/instances/{instance_id}/call"' in line:
                if line.startswith("deepbuilder_http_request_seconds_sum"):
                    total = float(line.split()[-1])
                elif line.startswith("deepbuilder_http_request_seconds_count"):
                    count = float(line.split()[-1])
        return total, count

    if not quiet:
        print(f"## {m.settings_note}")
    mp_httpx = out("manager ping, httpx keep-alive client", timed(httpx_call(ping_body), n))
    t0, c0 = server_sum()
    mp_raw = out("manager ping, http.client keep-alive", timed(raw_call(ping_body), n))
    t1, c1 = server_sum()
    server = (t1 - t0) / (c1 - c0) * 1e3
    ms_httpx = out("manager block_drop state, httpx", timed(httpx_call(state_body), n))
    if not quiet:
        print(f"  manager-side time per ping call (its middleware's clock, mean): {server:.3f} ms")
        print(f"overhead p50 ping  (httpx): {mp_httpx - base_ping:.3f} ms   (http.client): {mp_raw - base_ping:.3f} ms")
        print(f"overhead p50 state (httpx): {ms_httpx - base_state:.3f} ms")
    conn.close()
    return {"ping_httpx": mp_httpx, "ping_raw": mp_raw, "state_httpx": ms_httpx, "server": server}


if __name__ == "__main__":
    main()
