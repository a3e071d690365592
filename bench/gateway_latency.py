"""Fieldbus gateway latency: REST read of one variable (p50), a batch of 32, and subscription latency.

The gateway runs as its own process (``python -m fieldbus_gateway``, uvicorn + uvloop + httptools) against
each driver's real peer on loopback: the embedded sim PLC, pyads' AdsTestServer, a pymodbus server and an
asyncua server (the peers run in this process). Subscription latency: for ``sim`` from a PUT to the
WebSocket message; for the other drivers from a change made on the peer itself (not through the gateway)
to the WebSocket message (so it includes the poll period, ``poll_interval_s`` = 10 ms by default).

    .venv/bin/python bench/gateway_latency.py [--drivers sim,ads,modbus,opcua] [--n 2000]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import websockets
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fieldbus_gateway.peers import ModbusPeer, OpcuaPeer, ads_variable, free_port, start_ads_server  # noqa: E402

TOKEN = "bench-token"
N_BATCH = 32


def pct(values: list[float], q: int) -> float:
    return statistics.quantiles(values, n=100)[q - 1] if len(values) > 1 else values[0]


async def start_gateway(config: dict[str, Any], tmp: Path) -> tuple[subprocess.Popen[bytes], str]:
    path = tmp / "gateway.yaml"
    path.write_text(yaml.safe_dump(config))
    port = free_port()
    env = {**os.environ, "DEEPBUILDER_GATEWAY_PORT": str(port), "DEEPBUILDER_TOKEN": TOKEN,
           "DEEPBUILDER_GATEWAY_CONFIG": str(path), "DEEPBUILDER_LOG_LEVEL": "WARNING", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "fieldbus_gateway"], env=env, cwd=ROOT)
    url = f"http://127.0.0.1:{port}"
    async with httpx.AsyncClient() as c:
        for _ in range(200):
            try:
                if (await c.get(url + "/healthz")).status_code == 200:
                    return proc, url
            except httpx.HTTPError:
                pass
            await asyncio.sleep(0.1)
    proc.terminate()
    raise RuntimeError("gateway did not start")


async def measure_rest(url: str, one: str, batch: list[str], n: int) -> tuple[list[float], list[float]]:
    singles, batches = [], []
    async with httpx.AsyncClient(base_url=url) as c:
        for _ in range(50):
            (await c.get(f"/variables/{one}")).raise_for_status()
        for _ in range(n):
            t = time.perf_counter()
            r = await c.get(f"/variables/{one}")
            singles.append((time.perf_counter() - t) * 1e3)
            assert r.status_code == 200, r.text
        body = {"names": batch}
        for _ in range(n // 2):
            t = time.perf_counter()
            r = await c.post("/read", json=body)
            batches.append((time.perf_counter() - t) * 1e3)
            assert r.status_code == 200 and all(i["status"] == 200 for i in r.json()["items"]), r.text
    return singles, batches


async def measure_subscription(url: str, name: str, change: Any, rounds: int = 100) -> list[float]:
    """``change(i)`` makes the i-th change (async) and returns the value the WS message must carry."""
    out = []
    ws_url = url.replace("http", "ws") + f"/subscribe?names={name}"
    async with websockets.connect(ws_url) as ws:
        json.loads(await ws.recv())  # snapshot
        for i in range(rounds):
            await asyncio.sleep(0.013)  # de-phase from the poll period
            t = time.perf_counter()
            expected = await change(i)
            while True:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 5))
                if msg.get("event") == "change" and msg["value"] == expected:
                    break
            out.append((time.perf_counter() - t) * 1e3)
    return out


async def bench_sim(tmp: Path, n: int) -> dict[str, Any]:
    from fieldbus_gateway.config import DEFAULT_CONFIG

    config = yaml.safe_load(DEFAULT_CONFIG.read_text())
    proc, url = await start_gateway(config, tmp)
    try:
        names = [v["name"] for v in config["variables"]]
        batch = (names * 2)[:N_BATCH]
        singles, batches = await measure_rest(url, "GVL.FieldTC1", batch, n)
        async with httpx.AsyncClient(base_url=url, headers={"Authorization": f"Bearer {TOKEN}"}) as c:
            async def change(i: int) -> float:
                value = float(i % 90)
                await c.put("/variables/GVL.fMotorSpeed", json={"value": value})
                return value

            subs = await measure_subscription(url, "GVL.fMotorSpeed", change)
        return {"single": singles, "batch": batches, "sub": subs, "sub_kind": "PUT -> WS"}
    finally:
        proc.terminate()
        await asyncio.to_thread(proc.wait, 10)


async def bench_ads(tmp: Path, n: int) -> dict[str, Any]:
    names = [f"GVL.n{i}" for i in range(N_BATCH)]
    server, handler = start_ads_server([ads_variable(nm, "DINT", i) for i, nm in enumerate(names)])
    config = {"drivers": {"plc": {"kind": "ads"}}, "variables": [{"name": nm, "access": "rw"} for nm in names]}
    proc, url = await start_gateway(config, tmp)
    try:
        singles, batches = await measure_rest(url, names[0], names, n)
        var = handler.get_variable_by_name(names[1])

        async def change(i: int) -> int:
            var.value = (1000 + i).to_bytes(4, "little", signed=True)
            return 1000 + i

        subs = await measure_subscription(url, names[1], change)
        return {"single": singles, "batch": batches, "sub": subs, "sub_kind": "peer change -> WS"}
    finally:
        proc.terminate()
        await asyncio.to_thread(proc.wait, 10)
        server.stop()


async def bench_modbus(tmp: Path, n: int) -> dict[str, Any]:
    from pymodbus.client import AsyncModbusTcpClient

    peer = ModbusPeer()
    await peer.start()
    variables = [{"name": f"r{i}", "type": "DINT", "access": "rw", "address": f"holding:{2 * i}"}
                 for i in range(N_BATCH)]
    config = {"drivers": {"io": {"kind": "modbus", "port": peer.port}}, "variables": variables}
    proc, url = await start_gateway(config, tmp)
    side = AsyncModbusTcpClient("127.0.0.1", port=peer.port, retries=0)
    await side.connect()
    try:
        names = [v["name"] for v in variables]
        singles, batches = await measure_rest(url, names[0], names, n)

        async def change(i: int) -> int:
            await side.write_registers(2, [0, 1000 + i], device_id=1)  # r1, big-endian words
            return 1000 + i

        subs = await measure_subscription(url, "r1", change)
        return {"single": singles, "batch": batches, "sub": subs, "sub_kind": "peer change -> WS"}
    finally:
        side.close()
        proc.terminate()
        await asyncio.to_thread(proc.wait, 10)
        await peer.stop()


async def bench_opcua(tmp: Path, n: int) -> dict[str, Any]:
    from asyncua import ua

    nodes = {f"v{i}": (float(i), "Float") for i in range(N_BATCH)}
    peer = OpcuaPeer(nodes)
    await peer.start()
    variables = [{"name": k, "access": "rw", "address": f"ns={peer.ns};s={k}"} for k in nodes]
    config = {"drivers": {"ua": {"kind": "opcua", "endpoint": peer.endpoint}}, "variables": variables}
    proc, url = await start_gateway(config, tmp)
    try:
        names = list(nodes)
        singles, batches = await measure_rest(url, names[0], names, n)
        node = peer._server.get_node(f"ns={peer.ns};s=v1")

        async def change(i: int) -> float:
            await node.write_value(ua.Variant(float(1000 + i), ua.VariantType.Float))
            return float(1000 + i)

        subs = await measure_subscription(url, "v1", change)
        return {"single": singles, "batch": batches, "sub": subs, "sub_kind": "peer change -> WS"}
    finally:
        proc.terminate()
        await asyncio.to_thread(proc.wait, 10)
        await peer.stop()


async def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--drivers", default="sim,ads,modbus,opcua")
    parser.add_argument("--n", type=int, default=2000, help="single reads per driver (batches: n/2)")
    args = parser.parse_args()
    benches = {"sim": bench_sim, "ads": bench_ads, "modbus": bench_modbus, "opcua": bench_opcua}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.drivers.split(","):
            r = await benches[name](Path(tmp), args.n)
            rows.append((name, r))
    print("| driver | read 1 p50 / p90 (ms) | batch of 32 p50 / p90 (ms) | subscription p50 / p90 (ms) "
          "| sub. measured |")
    print("|---|---|---|---|---|")
    for name, r in rows:
        print(f"| {name} | {pct(r['single'], 50):.2f} / {pct(r['single'], 90):.2f} | "
              f"{pct(r['batch'], 50):.2f} / {pct(r['batch'], 90):.2f} | "
              f"{pct(r['sub'], 50):.2f} / {pct(r['sub'], 90):.2f} | {r['sub_kind']} |")
    print(f"\ncommand: .venv/bin/python bench/gateway_latency.py --drivers {args.drivers} --n {args.n}")


if __name__ == "__main__":
    asyncio.run(main())
