"""The opcua driver against a real asyncua server on a free loopback port."""

from __future__ import annotations

from pathlib import Path

from fieldbus_gateway.peers import OpcuaPeer
from tests.fieldbus_gateway.conftest import AUTH, serve_gateway, wait_connected, wait_until, write_config

NODES = {"Temp": (20.5, "Float"), "Count": (3, "Int16"), "On": (False, "Boolean"), "Big": (5, "Int64"),
         "Name": ("abc", "String"), "Arr": ([1.0, 2.0, 3.0], "Double")}


def config(tmp_path: Path, peer: OpcuaPeer) -> Path:
    variables = [{"name": f"PLC.{n}", "access": "rw", "address": f"ns=2;s={n}"} for n in NODES]
    variables[0].update(min=0, max=300)
    variables.append({"name": "PLC.Missing", "access": "rw", "type": "INT", "address": "ns=2;s=Missing"})
    drivers = {"ua": {"kind": "opcua", "endpoint": peer.endpoint, "timeout_s": 2.0, "probe_interval_s": 0.2,
                      "backoff_max_s": 0.3}}
    return write_config(tmp_path, drivers, variables)


async def test_types_read_write_errors(tmp_path: Path) -> None:
    peer = OpcuaPeer(NODES)
    await peer.start()
    try:
        async with serve_gateway(config(tmp_path, peer)) as c:
            await wait_connected(c)
            rows = {v["name"]: v["type"] for v in (await c.get("/variables")).json()["variables"]}
            assert rows["PLC.Temp"] == "REAL" and rows["PLC.Count"] == "INT" and rows["PLC.Big"] == "LINT"
            assert rows["PLC.Arr"] == "ARRAY[0..2] OF LREAL"
            # a Python float to a Float node: the driver wraps it in the node's own variant type
            r = await c.post("/write", headers=AUTH, json={"items": [
                {"name": "PLC.Temp", "value": 215}, {"name": "PLC.Count", "value": -4},
                {"name": "PLC.On", "value": True}, {"name": "PLC.Name", "value": "PETG"},
                {"name": "PLC.Arr", "value": [4, 5.5, 6]}]})
            assert r.status_code == 200, r.text
            assert await peer.read("Temp") == 215.0 and await peer.read("Count") == -4
            names = ["PLC.Temp", "PLC.Count", "PLC.On", "PLC.Name", "PLC.Arr", "PLC.Missing"]
            items = (await c.post("/read", json={"names": names})).json()["items"]
            assert [i.get("value") for i in items[:5]] == [215.0, -4, True, "PETG", [4.0, 5.5, 6.0]]
            assert items[5]["status"] == 502
            assert (await c.put("/variables/PLC.Temp", json={"value": 301}, headers=AUTH)).status_code == 422
            assert (await c.put("/variables/PLC.Count", json={"value": 40000}, headers=AUTH)).status_code == 422
    finally:
        await peer.stop()


async def test_peer_stopped_then_restarted(tmp_path: Path) -> None:
    peer = OpcuaPeer(NODES)
    await peer.start()
    try:
        async with serve_gateway(config(tmp_path, peer)) as c:
            await wait_connected(c)
            await c.put("/variables/PLC.Count", json={"value": 11}, headers=AUTH)
            await peer.stop()

            async def down() -> bool:
                return (await c.get("/variables/PLC.Count")).status_code == 503

            await wait_until(down, timeout_s=10)
            assert (await c.get("/healthz")).json()["unreachable"] == ["ua"]
            await peer.start()

            async def up() -> bool:
                r = await c.get("/variables/PLC.Count")
                return r.status_code == 200 and r.json()["value"] == 11

            await wait_until(up, timeout_s=20)
    finally:
        await peer.stop()
