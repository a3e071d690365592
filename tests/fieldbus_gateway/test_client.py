"""The typed client against a real gateway process (python -m fieldbus_gateway) with a fast sim."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from fieldbus_gateway.client import GatewayClient, GatewayError
from tests.support.server import service_process

TOKEN = "client-token"


@pytest.fixture
def gateway_url() -> Iterator[str]:
    env = {"DEEPBUILDER_TOKEN": TOKEN, "DEEPBUILDER_GATEWAY_TIME_SCALE": "40"}
    with service_process("fieldbus_gateway", "DEEPBUILDER_GATEWAY_PORT", env) as url:
        yield url


def test_client_drives_the_extruder(gateway_url: str) -> None:
    with GatewayClient(gateway_url, token=TOKEN) as gw:
        names = {v.name for v in gw.variables()}
        assert {"GVL.fMiniNozzleSP", "GVL.FieldTC1", "GVL.RunPositive"} <= names
        with pytest.raises(GatewayError) as info:
            gw.run_extruder()
        assert info.value.status == 409 and info.value.code == "interlock"
        with pytest.raises(GatewayError) as info:
            gw.heat_nozzle(400.0)
        assert info.value.status == 422
        gw.heat_nozzle(205.0)
        temp = gw.wait_for_nozzle(timeout_s=20, poll_s=0.05)
        assert abs(temp - 205.0) <= 5.0
        gw.run_extruder(speed_pct=100)
        assert gw.value("GVL.bMotorRunning") is True
        gw.stop_extruder()
        time.sleep(0.05)
        assert gw.value("GVL.bMotorRunning") is False
        gw.shutdown()
        assert gw.value("GVL.ENABLE") is False
    with GatewayClient(gateway_url) as anonymous, pytest.raises(GatewayError) as info:
        anonymous.set_fan(True)
    assert info.value.status == 401
