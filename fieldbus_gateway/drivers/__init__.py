"""PLC drivers: ``sim`` (embedded extruder PLC), ``ads`` (pyads), ``modbus`` (pymodbus), ``opcua`` (asyncua)."""

from __future__ import annotations

from typing import Any

from fieldbus_gateway.drivers.base import Driver, Variable
from fieldbus_gateway.traffic import TrafficLog


def make_driver(name: str, config: Any, traffic: TrafficLog) -> Driver:
    """Build the driver a config entry names (imports the protocol library only when used)."""
    if config.kind == "sim":
        from fieldbus_gateway.drivers.sim import SimDriver

        return SimDriver(name, config, traffic)
    if config.kind == "ads":
        from fieldbus_gateway.drivers.ads import AdsDriver

        return AdsDriver(name, config, traffic)
    if config.kind == "modbus":
        from fieldbus_gateway.drivers.modbus import ModbusDriver

        return ModbusDriver(name, config, traffic)
    from fieldbus_gateway.drivers.opcua import OpcuaDriver

    return OpcuaDriver(name, config, traffic)


__all__ = ["Driver", "Variable", "make_driver"]
