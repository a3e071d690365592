"""The modbus driver against a real pymodbus server on a free loopback port."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import websockets

from fieldbus_gateway.drivers.modbus import decode, encode
from fieldbus_gateway.peers import ModbusPeer
from fieldbus_gateway.types import parse_type
from tests.fieldbus_gateway.conftest import AUTH, serve_gateway, wait_connected, wait_until, write_config

VARS = [
    {"name": "pump.on", "type": "BOOL", "access": "rw", "address": "coil:3"},
    {"name": "door.closed", "type": "BOOL", "access": "r", "address": "discrete:1"},
    {"name": "temp", "type": "REAL", "access": "rw", "address": "holding:10", "min": -50, "max": 400, "unit": "degC"},
    {"name": "count", "type": "DINT", "access": "rw", "address": "holding:12"},
    {"name": "small", "type": "SINT", "access": "rw", "address": "holding:14"},
    {"name": "big", "type": "LREAL", "access": "rw", "address": "holding:15"},
    {"name": "label", "type": "STRING(6)", "access": "rw", "address": "holding:19"},
    {"name": "arr", "type": "ARRAY[0..2] OF INT", "access": "rw", "address": "holding:30"},
    {"name": "raw", "type": "UINT", "access": "r", "address": "input:0"},
    {"name": "far", "type": "INT", "access": "rw", "address": "holding:5000"},
]


def config(tmp_path: Path, port: int) -> Path:
    drivers = {"io": {"kind": "modbus", "port": port, "timeout_s": 0.3, "probe_interval_s": 0.2,
                      "backoff_max_s": 0.3}}
    return write_config(tmp_path, drivers, VARS)


def test_register_codec() -> None:
    for text, value in [("REAL", 1.5), ("DINT", -70000), ("LREAL", 1e100), ("SINT", -5), ("STRING(5)", "abc"),
                        ("ARRAY[0..1] OF UDINT", [1, 2**32 - 1])]:
        t = parse_type(text)
        for little in (False, True):
            assert decode(t, encode(t, value, little), little) == value
    assert encode(parse_type("DINT"), 0x12345678) == [0x1234, 0x5678]
    assert encode(parse_type("DINT"), 0x12345678, little_words=True) == [0x5678, 0x1234]


async def test_read_write_batch_and_errors(tmp_path: Path) -> None:
    peer = ModbusPeer()
    await peer.start()
    try:
        async with serve_gateway(config(tmp_path, peer.port)) as c:
            await wait_connected(c)
            r = await c.post("/write", headers=AUTH, json={"items": [
                {"name": "pump.on", "value": True}, {"name": "temp", "value": 212.5}, {"name": "count", "value": -9},
                {"name": "small", "value": -7}, {"name": "big", "value": 1.0e-3}, {"name": "label", "value": "PLA"},
                {"name": "arr", "value": [1, -2, 3]}]})
            assert r.status_code == 200, r.text
            names = ["pump.on", "door.closed", "temp", "count", "small", "big", "label", "arr", "raw"]
            items = (await c.post("/read", json={"names": names})).json()["items"]
            assert [i["value"] for i in items] == [True, False, 212.5, -9, -7, 1.0e-3, "PLA", [1, -2, 3], 0]
            assert (await c.put("/variables/door.closed", json={"value": True}, headers=AUTH)).status_code == 403
            assert (await c.put("/variables/temp", json={"value": 401}, headers=AUTH)).status_code == 422
            assert (await c.put("/variables/small", json={"value": 128}, headers=AUTH)).status_code == 422
            r = await c.get("/variables/far")  # outside the device's registers: Modbus exception 2
            assert r.status_code == 502 and "exception 2" in r.json()["detail"]
            items = (await c.post("/read", json={"names": ["far", "temp"]})).json()["items"]
            assert [i["status"] for i in items] == [502, 200]
    finally:
        await peer.stop()


async def test_peer_stopped_then_restarted(tmp_path: Path) -> None:
    peer = ModbusPeer()
    await peer.start()
    try:
        async with serve_gateway(config(tmp_path, peer.port)) as c:
            await wait_connected(c)
            await c.put("/variables/count", json={"value": 77}, headers=AUTH)
            ws = await websockets.connect(str(c.base_url).replace("http", "ws") + "/subscribe?names=count")
            assert json.loads(await ws.recv())["items"][0]["value"] == 77
            await peer.stop()
            msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
            assert msg["name"] == "count" and msg["quality"] == "bad"

            async def down() -> bool:
                return (await c.get("/variables/count")).status_code == 503

            await wait_until(down, timeout_s=10)
            assert (await c.get("/healthz")).json()["unreachable"] == ["io"]
            plc = [e for e in (await c.get("/traffic")).json()["entries"] if e["channel"] == "plc"]
            assert any(e["dir"] == "<" and e["status"] == 503 for e in plc)  # the failed read's answer line (red)
            await peer.start()

            async def up() -> bool:
                return (await c.get("/variables/count")).status_code == 200

            await wait_until(up, timeout_s=15)  # (the restarted server starts with zeroed registers)
            assert (await c.put("/variables/count", json={"value": 78}, headers=AUTH)).status_code == 200
            assert (await c.get("/variables/count")).json()["value"] == 78
            values = []
            while 78 not in values:  # the subscription recovers by itself too
                msg = json.loads(await asyncio.wait_for(ws.recv(), 10))
                values.append(msg["value"])
                assert msg["quality"] == ("good" if msg["value"] is not None else "bad")
            await ws.close()
    finally:
        await peer.stop()
