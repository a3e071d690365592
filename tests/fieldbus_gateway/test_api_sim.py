"""The HTTP/WS API against the default config (embedded sim PLC), on a real uvicorn server."""

from __future__ import annotations

import asyncio
import json

import pytest
import websockets

from tests.fieldbus_gateway.conftest import AUTH, serve_gateway, wait_until


async def test_symbol_table_and_read() -> None:
    async with serve_gateway() as c:
        rows = {v["name"]: v for v in (await c.get("/variables")).json()["variables"]}
        assert rows["GVL.FieldTC1"]["type"] == "INT" and rows["GVL.FieldTC1"]["access"] == "r"
        assert rows["GVL.fMiniNozzleSP"]["type"] == "LREAL" and rows["GVL.fMiniNozzleSP"]["max"] == 260
        assert rows["GVL.aFieldTC"]["type"] == "ARRAY[1..2] OF INT"
        r = (await c.get("/variables/GVL.FieldTC1")).json()
        assert r["value"] == 250 and r["quality"] == "good" and r["type"] == "INT"


async def test_write_errors_have_real_statuses() -> None:
    async with serve_gateway() as c:
        sp = "/variables/GVL.fMiniNozzleSP"
        assert (await c.put(sp, json={"value": 200})).status_code == 401
        assert (await c.put(sp, json={"value": 200}, headers={"Authorization": "Bearer wrong"})).status_code == 401
        r = await c.put(sp, json={"value": 261}, headers=AUTH)
        assert r.status_code == 422 and r.json()["error"] == "out_of_limits"
        r = await c.put(sp, json={"value": "hot"}, headers=AUTH)
        assert r.status_code == 422 and r.json()["error"] == "type_mismatch"
        r = await c.put("/variables/GVL.FieldTC1", json={"value": 2000}, headers=AUTH)
        assert r.status_code == 403 and r.json()["error"] == "read_only"
        r = await c.put("/variables/GVL.nothing", json={"value": 1}, headers=AUTH)
        assert r.status_code == 404 and r.json()["error"] == "unknown_variable"
        assert (await c.get("/variables/GVL.nothing")).status_code == 404
        r = await c.put(sp, json={"value": 260}, headers=AUTH)
        assert r.status_code == 200 and (await c.get(sp)).json()["value"] == 260.0


async def test_batches() -> None:
    async with serve_gateway() as c:
        r = await c.post("/write", headers=AUTH, json={"items": [
            {"name": "GVL.bFanOn", "value": True}, {"name": "GVL.fMiniNozzleSP", "value": 999}]})
        assert r.status_code == 422
        assert [i["status"] for i in r.json()["items"]] == [200, 422]
        assert (await c.get("/variables/GVL.bFanOn")).json()["value"] is False  # nothing was written
        r = await c.post("/write", headers=AUTH, json={"items": [
            {"name": "GVL.bFanOn", "value": True}, {"name": "GVL.fMotorSpeed", "value": 80}]})
        assert r.status_code == 200 and all(i["status"] == 200 for i in r.json()["items"])
        names = ["GVL.bFanOn", "GVL.fMotorSpeed", "GVL.nope", "GVL.sState"]
        items = (await c.post("/read", json={"names": names})).json()["items"]
        assert [i["status"] for i in items] == [200, 200, 404, 200]
        assert items[0]["value"] is True and items[1]["value"] == 80.0
        assert (await c.post("/read", json={"names": []})).status_code == 422


async def test_heats_then_interlock_lets_motor_run() -> None:
    async with serve_gateway(time_scale=40.0) as c:
        r = await c.put("/variables/GVL.RunPositive", json={"value": True}, headers=AUTH)
        assert r.status_code == 409 and r.json()["error"] == "interlock"
        await c.post("/write", headers=AUTH, json={"items": [
            {"name": "GVL.ENABLE", "value": True}, {"name": "GVL.Override", "value": True},
            {"name": "GVL.fMiniNozzleSP", "value": 200.0}]})
        r = await c.put("/variables/GVL.RunPositive", json={"value": True}, headers=AUTH)
        assert r.status_code == 409 and "within 5 C" in r.json()["detail"]

        async def hot() -> bool:
            return abs((await c.get("/variables/GVL.FieldTC1")).json()["value"] / 10 - 200.0) <= 5

        await wait_until(hot, timeout_s=15)
        assert (await c.put("/variables/GVL.RunPositive", json={"value": True}, headers=AUTH)).status_code == 200
        await wait_until(lambda: True, 0.1)
        assert (await c.get("/variables/GVL.bMotorRunning")).json()["value"] is True


async def test_legacy_twincat_round_trip() -> None:
    async with serve_gateway(time_scale=5.0) as c:
        read = {"request_type": "read", "names": ["GVL.FieldTC1", "GVL.fMiniNozzleSP", "GVL.bFanOn"],
                "types": ["int", "lreal", "bool"]}
        r = await c.post("/twincat", json=read)
        assert r.status_code == 200
        body = r.json()
        assert body["names"] == read["names"] and body["types"] == read["types"] and len(body["values"]) == 3
        assert isinstance(body["values"][0], int)
        # GET with a JSON body, as the original allowed
        r = await c.request("GET", "/twincat", content=json.dumps(read))
        assert r.status_code == 200
        write = {"request_type": "write", "names": ["GVL.fMiniNozzleSP", "GVL.bFanOn"], "types": ["lreal", "bool"],
                 "values": [215.5, True]}
        assert (await c.post("/twincat", json=write)).status_code == 401
        r = await c.post("/twincat", json=write, headers=AUTH)
        assert r.status_code == 200 and r.json()["values"] == [215.5, True]
        r = await c.post("/twincat", json={**read, "types": ["dint", "lreal", "bool"]})  # the original's width
        assert r.status_code == 422 and r.json()["message"]
        r = await c.post("/twincat", json={"request_type": "read", "names": ["GVL.gone"]})
        assert r.status_code == 404 and r.json()["names"] == ["GVL.gone"]
        r = await c.post("/twincat", json={**write, "values": [999, True]}, headers=AUTH)
        assert r.status_code == 422
        assert (await c.get("/variables/GVL.fMiniNozzleSP")).json()["value"] == 215.5
        r = await c.get("/twincat", params={"request_type": "read", "names": "GVL.bFanOn"})
        assert r.json()["values"] == [True]
        assert (await c.post("/twincat", json={"request_type": "poke", "names": ["x"]})).status_code == 422


async def test_legacy_open_writes_only_when_allowed() -> None:
    async with serve_gateway(legacy_writes_without_token=True) as c:
        write = {"request_type": "write", "names": ["GVL.bFanOn"], "values": ["true"]}
        assert (await c.post("/twincat", json=write)).status_code == 200
        assert (await c.put("/variables/GVL.bFanOn", json={"value": False})).status_code == 401


async def test_subscribe_pushes_changes() -> None:
    async with serve_gateway() as c:
        url = str(c.base_url).replace("http", "ws") + "/subscribe?names=GVL.bFanOn,GVL.fMotorSpeed"
        async with websockets.connect(url) as ws:
            snap = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert snap["event"] == "snapshot" and len(snap["items"]) == 2
            await c.put("/variables/GVL.bFanOn", json={"value": True}, headers=AUTH)
            seen = {}
            while seen.get("GVL.bFanOn") is not True:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 5))
                assert msg["event"] == "change"
                seen[msg["name"]] = msg["value"]
        async with websockets.connect(str(c.base_url).replace("http", "ws") + "/subscribe?names=nope") as ws:
            msg = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert msg["error"] == "unknown_variable"
            with pytest.raises(websockets.ConnectionClosed) as info:
                await asyncio.wait_for(ws.recv(), 5)
            assert info.value.rcvd is not None and info.value.rcvd.code == 4404


async def test_traffic_monitor_and_health() -> None:
    async with serve_gateway() as c:
        r = await c.get("/variables/GVL.FieldTC1", headers={"X-Request-ID": "trace-me"})
        assert r.headers["x-request-id"] == "trace-me"
        entries = (await c.get("/traffic")).json()["entries"]
        mine = [e for e in entries if e["request_id"] == "trace-me"]
        assert [e["channel"] for e in mine] == ["http", "plc", "plc", "http"]
        assert "GVL.FieldTC1" in mine[1]["text"] and mine[-1]["status"] == 200
        page = await c.get("/")
        assert page.status_code == 200 and "<script" in page.text and "/subscribe" in page.text
        metrics = (await c.get("/metrics")).text
        assert 'deepbuilder_plc_requests_total{driver="extruder",op="read",outcome="ok"}' in metrics
        health = (await c.get("/healthz")).json()
        assert health["drivers"]["extruder"]["state"] == "connected" and health["unreachable"] == []


async def test_original_ros_node_flow_over_legacy_route() -> None:
    """The original ROS node's sequence, in the original format only: heat, poll FieldTC1, run, stop."""
    async with serve_gateway(time_scale=40.0) as c:
        async def twincat(body: dict) -> dict:
            r = await c.post("/twincat", json=body, headers=AUTH)
            assert r.status_code == 200, r.text
            return r.json()

        await twincat({"request_type": "write", "names": ["GVL.Reset", "GVL.ENABLE", "GVL.Override"],
                       "types": ["bool", "bool", "bool"], "values": [True, True, True]})
        await twincat({"request_type": "write", "names": ["GVL.fMiniNozzleSP"], "types": ["lreal"],
                       "values": [195.0]})

        async def at_temperature() -> bool:
            tc = (await twincat({"request_type": "read", "names": ["GVL.FieldTC1"], "types": ["int"]}))["values"][0]
            return abs(tc / 10.0 - 195.0) <= 5.0

        await wait_until(at_temperature, timeout_s=15)
        await twincat({"request_type": "write", "names": ["GVL.RunPositive"], "types": ["bool"], "values": [True]})
        got = await twincat({"request_type": "read", "names": ["GVL.bMotorRunning", "GVL.aFieldTC", "GVL.sState",
                                                               "GVL.tMotorRunTime", "GVL.dToday", "GVL.nMotorDir"],
                             "types": ["bool", "int[2]", "string", "time", "date", "sint"]})
        running, temps, state, _, today, direction = got["values"]
        assert running is True and len(temps) == 2 and state.startswith("extruding") and direction == 1
        assert len(today) == 10
        await twincat({"request_type": "write", "names": ["GVL.Stop"], "types": ["bool"], "values": [True]})
        await wait_until(lambda: True, 0.1)
        got = await twincat({"request_type": "read", "names": ["GVL.bMotorRunning", "GVL.RunPositive"]})
        assert got["values"] == [False, False]


async def test_inputs_the_fuzzer_broke_are_4xx() -> None:
    """Regressions found by schema fuzzing (test_fuzz.py): each once gave a 500 or a reset connection."""
    async with serve_gateway() as c:
        r = await c.get("/traffic", params={"since": 2**80})
        assert r.status_code == 422 and "since" in r.json()["detail"]
        body = {"request_type": "write", "names": ["GVL.fMotorSpeed"], "types": ["no such type"], "values": [2**70]}
        r = await c.post("/twincat", json=body, headers=AUTH)  # the error echoes the request, bigint included
        assert r.status_code == 422 and r.json()["values"] == [2**70]
        r = await c.request("OPTIONS", "/variables/GVL.FieldTC1")
        assert r.status_code == 405 and r.headers["allow"] == "GET, PUT"  # both routes of the path (RFC 9110)
        r = await c.post("/read", content=b"\xff\xfe", headers={"Content-Type": "application/json"})
        assert r.status_code in (400, 422) and "error" in r.json()
