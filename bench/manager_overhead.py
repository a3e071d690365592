"""Round trip of a no-op call through the manager vs the same call in-process (target: overhead
<= 1 ms p50), plus a real command (block_drop ``state``) both ways.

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

from manager_common import BenchManager, pct

from services.worker.scenes.base import NoArgs
from services.worker.scenes.block_drop import BlockDropConfig, BlockDropScene


def timed(fn: Callable[[], object], n: int) -> list[float]:
    for _ in range(min(200, n)):
        fn()
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return out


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

    m = BenchManager()
    try:
        iid = m.start("bench-overhead")["id"]
        m.client.post(f"/instances/{iid}/call", json={"command": "drop", "args": {"pose": {"position": [0, 0, 0.1]}}})
        path = f"/instances/{iid}/call"
        ping_body = orjson.dumps({"command": "ping", "args": {}})
        state_body = orjson.dumps({"command": "state", "args": {}})
        hdrs = {"content-type": "application/json"}

        def httpx_call(body: bytes) -> Callable[[], object]:
            return lambda: orjson.loads(m.client.post(path, content=body, headers=hdrs).content)

        conn = http.client.HTTPConnection("127.0.0.1", m.port)

        def raw_call(body: bytes) -> Callable[[], object]:
            def one() -> object:
                conn.request("POST", path, body=body, headers=hdrs)
                return orjson.loads(conn.getresponse().read())
            return one

        def server_mean_ms() -> tuple[float, float]:
            text = m.client.get("/metrics").text
            total = count = 0.0
            for line in text.splitlines():
                if 'route="/instances/{instance_id}/call"' in line:
                    if line.startswith("deepbuilder_http_request_seconds_sum"):
                        total = float(line.split()[-1])
                    elif line.startswith("deepbuilder_http_request_seconds_count"):
                        count = float(line.split()[-1])
            return total, count

        mp_httpx = show("manager ping, httpx keep-alive client", timed(httpx_call(ping_body), n))
        t0, c0 = server_mean_ms()
        mp_raw = show("manager ping, http.client keep-alive", timed(raw_call(ping_body), n))
        t1, c1 = server_mean_ms()
        print(f"  manager-side time per ping call (its middleware's clock, mean): {(t1 - t0) / (c1 - c0) * 1e3:.3f} ms")
        ms_httpx = show("manager block_drop state, httpx", timed(httpx_call(state_body), n))
        print(f"overhead p50 ping  (httpx): {mp_httpx - base_ping:.3f} ms   (http.client): {mp_raw - base_ping:.3f} ms")
        print(f"overhead p50 state (httpx): {ms_httpx - base_state:.3f} ms")
        conn.close()
    finally:
        m.close()


if __name__ == "__main__":
    main()
