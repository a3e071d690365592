"""A driver's stop() ends even when its supervisor survives a cancel (Python 3.11's ``asyncio.wait_for`` could swallow
a cancel that met its timeout, bpo-42130: a CI run's gateway then never shut down). The real sim driver, its
supervisor made to swallow the first cancel as that race did."""

from __future__ import annotations

import asyncio
import time

from fieldbus_gateway.config import SimDriverConfig
from fieldbus_gateway.drivers.base import STOPPED, Variable
from fieldbus_gateway.drivers.sim import SimDriver
from fieldbus_gateway.traffic import TrafficLog


class SwallowsOneCancel(SimDriver):
    swallowed = 0

    async def _supervise(self) -> None:
        while True:
            try:
                await super()._supervise()
            except asyncio.CancelledError:
                if self.swallowed:
                    raise
                self.swallowed += 1  # the lost cancel: the loop goes on probing


async def test_stop_ends_a_supervisor_that_survived_a_cancel() -> None:
    config = SimDriverConfig.model_validate({"kind": "sim", "probe_interval_s": 0.01})
    driver = SwallowsOneCancel("plc", config, TrafficLog())
    await driver.start([Variable(name="GVL.FieldTC1", driver="plc", type=None, access="read", min=None, max=None,
                                 unit="", description="", address="GVL.FieldTC1")])
    await asyncio.sleep(0.05)  # a few probes
    started = time.monotonic()
    await asyncio.wait_for(driver.stop(), 10)
    assert time.monotonic() - started < 2.0  # one cancel more after STOP_RECANCEL_S, not a wait on a live loop
    assert driver.swallowed == 1 and driver._task is not None and driver._task.done()
    assert driver.state == STOPPED
