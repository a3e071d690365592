"""The ads driver against pyads' own AdsTestServer, wrapped to answer ADS 1808.

AdsLib always dials port 48898, so each test's server listens on a loopback address of its own (``free_ads_ip``),
not on a fixed 127.0.0.1:48898 that a parallel run would share.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from fieldbus_gateway.peers import ads_variable, free_ads_ip, restart_ads_server, start_ads_server
from tests.fieldbus_gateway.conftest import AUTH, serve_gateway, wait_connected, wait_until, write_config

PLC = [("GVL.nCount", "INT", -5), ("GVL.fTemp", "LREAL", 21.5), ("GVL.bOn", "BOOL", False),
       ("GVL.nSmall", "SINT", -3), ("GVL.nBig", "LINT", 2**40), ("GVL.sName", "STRING(20)", "abc"),
       ("GVL.aVals", "ARRAY[0..3] OF DINT", [1, 2, 3, 4]), ("GVL.fReal", "REAL", 1.5),
       ("GVL.aNames", "ARRAY[1..2] OF STRING(5)", ["ab", "cd"]), ("GVL.tWait", "TIME", 1500),
       ("GVL.nWord", "UDINT", 2**32 - 1)]


@pytest.fixture
def ads_ip() -> str:
    return free_ads_ip()


@pytest.fixture
def ads_server(ads_ip: str):  # type: ignore[no-untyped-def]
    server, handler = start_ads_server([ads_variable(n, t, v) for n, t, v in PLC], ip=ads_ip)
    holder = {"server": server, "handler": handler}
    yield holder
    holder["server"].stop()


def config(tmp_path: Path, ip: str) -> Path:
    variables = [{"name": n, "access": "rw", "min": -100 if n == "GVL.nCount" else None,
                  "max": 100 if n == "GVL.nCount" else None} for n, _, _ in PLC]
    variables.append({"name": "GVL.notOnPlc", "type": "INT", "access": "rw"})
    drivers = {"plc": {"kind": "ads", "ams_net_id": f"{ip}.1.1", "ip_address": ip, "timeout_s": 0.3,
                       "probe_interval_s": 0.2, "backoff_max_s": 0.3}}
    return write_config(tmp_path, drivers, variables)


async def test_types_looked_up_read_write(ads_server: dict, ads_ip: str, tmp_path: Path) -> None:
    async with serve_gateway(config(tmp_path, ads_ip)) as c:
        await wait_connected(c)
        rows = {v["name"]: v["type"] for v in (await c.get("/variables")).json()["variables"]}
        assert rows["GVL.nCount"] == "INT" and rows["GVL.nSmall"] == "SINT" and rows["GVL.nBig"] == "LINT"
        assert rows["GVL.sName"] == "STRING(20)" and rows["GVL.aVals"] == "ARRAY[0..3] OF DINT"
        names = [n for n, _, _ in PLC]
        items = (await c.post("/read", json={"names": names})).json()["items"]
        assert [i["value"] for i in items] == [v for _, _, v in PLC]
        r = await c.post("/write", headers=AUTH, json={"items": [
            {"name": "GVL.nCount", "value": 42}, {"name": "GVL.fTemp", "value": -1.25},
            {"name": "GVL.bOn", "value": True}, {"name": "GVL.sName", "value": "nozzle"},
            {"name": "GVL.aVals", "value": [9, -8, 7, -6]}, {"name": "GVL.nBig", "value": -(2**62)},
            {"name": "GVL.aNames", "value": ["xyz", ""]}, {"name": "GVL.tWait", "value": "T#2s250ms"}]})
        assert r.status_code == 200, r.text
        got = {i["name"]: i["value"] for i in (await c.post("/read", json={"names": names})).json()["items"]}
        assert got["GVL.nCount"] == 42 and got["GVL.fTemp"] == -1.25 and got["GVL.bOn"] is True
        assert got["GVL.sName"] == "nozzle" and got["GVL.aVals"] == [9, -8, 7, -6] and got["GVL.nBig"] == -(2**62)
        assert got["GVL.aNames"] == ["xyz", ""] and got["GVL.tWait"] == 2250
        summable = [n for n in names if n != "GVL.aNames"]  # no string arrays: one ADS sum request
        items = (await c.post("/read", json={"names": summable})).json()["items"]
        assert {i["name"]: i["value"] for i in items} == {n: got[n] for n in summable}
        for name in names:  # single reads (by handle) agree with the batch
            assert (await c.get(f"/variables/{name}")).json()["value"] == got[name]
        assert (await c.put("/variables/GVL.nSmall", json={"value": 200}, headers=AUTH)).status_code == 422
        assert (await c.put("/variables/GVL.nCount", json={"value": 101}, headers=AUTH)).status_code == 422
        assert (await c.put("/variables/GVL.sName", json={"value": "x" * 21}, headers=AUTH)).status_code == 422


async def test_symbol_missing_on_plc_answers_1808_and_link_survives(ads_server: dict, ads_ip: str,
                                                                   tmp_path: Path) -> None:
    async with serve_gateway(config(tmp_path, ads_ip)) as c:
        await wait_connected(c)
        r = await c.get("/variables/GVL.notOnPlc")
        assert r.status_code == 502 and "1808" in r.json()["detail"]
        assert (await c.get("/variables/GVL.nCount")).status_code == 200  # the link is still up
        items = (await c.post("/read", json={"names": ["GVL.notOnPlc", "GVL.bOn"]})).json()["items"]
        assert [i["status"] for i in items] == [502, 200]


async def test_peer_stopped_then_restarted(ads_server: dict, ads_ip: str, tmp_path: Path) -> None:
    async with serve_gateway(config(tmp_path, ads_ip)) as c:
        await wait_connected(c)
        assert (await c.get("/variables/GVL.nCount")).status_code == 200
        ads_server["server"].stop()
        await asyncio.sleep(0.2)

        async def down() -> bool:
            r = await c.get("/variables/GVL.nCount")
            return r.status_code == 503

        await wait_until(down, timeout_s=10)
        health = (await c.get("/healthz")).json()
        assert health["unreachable"] == ["plc"] and health["drivers"]["plc"]["state"] == "unreachable"
        assert (await c.put("/variables/GVL.nCount", json={"value": 1}, headers=AUTH)).status_code == 503
        ads_server["server"] = await asyncio.to_thread(restart_ads_server, ads_server["handler"], ads_ip)

        async def up() -> bool:
            return (await c.get("/variables/GVL.nCount")).status_code == 200

        await wait_until(up, timeout_s=15)
        assert (await c.get("/healthz")).json()["unreachable"] == []


async def test_plc_down_at_start_then_types_arrive(ads_ip: str, tmp_path: Path) -> None:
    async with serve_gateway(config(tmp_path, ads_ip)) as c:
        rows = {v["name"]: v["type"] for v in (await c.get("/variables")).json()["variables"]}
        assert rows["GVL.nCount"] is None  # nothing to look it up from yet
        r = await c.get("/variables/GVL.nCount")
        assert r.status_code == 503 and r.json()["driver"] == "plc"
        assert (await c.put("/variables/GVL.nCount", json={"value": 1}, headers=AUTH)).status_code == 503
        server, _ = await asyncio.to_thread(start_ads_server, [ads_variable(n, t, v) for n, t, v in PLC], ads_ip)
        try:
            async def up() -> bool:
                return (await c.get("/variables/GVL.nCount")).status_code == 200

            await wait_until(up, timeout_s=15)
            rows = {v["name"]: v["type"] for v in (await c.get("/variables")).json()["variables"]}
            assert rows["GVL.nCount"] == "INT" and rows["GVL.aVals"] == "ARRAY[0..3] OF DINT"
        finally:
            server.stop()
