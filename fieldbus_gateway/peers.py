"""Real protocol peers on loopback for tests, benchmarks and demos (not used by the service itself).

- :class:`SafeAdvancedHandler`: pyads' ``AdvancedHandler`` answering ADS error 1808 for unknown symbols
  (the stock one raises KeyError, which kills the test server's client thread and breaks the link).
- :func:`start_ads_server`: an ``AdsTestServer`` with typed PLC variables.
- :class:`ModbusPeer`, :class:`OpcuaPeer`: a pymodbus simulator server and an asyncua server that can be
  stopped and restarted on the same port (to test reconnection).
"""

from __future__ import annotations

import asyncio
import random
import socket
import struct
import time
from typing import Any

from fieldbus_gateway.types import parse_type

ADS_SYMBOL_NOT_FOUND = 1808
_ADS_READ, _ADS_READWRITE = 2, 9


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def free_ads_ip(port: int = 48898) -> str:
    """A loopback address whose ADS port is free. AdsLib always dials port 48898, so test servers that may run
    at the same time (other test runs, a benchmark) need distinct addresses; all of 127.0.0.0/8 is loopback."""
    rng = random.Random()
    for _ in range(100):
        ip = f"127.{rng.randint(1, 254)}.{rng.randint(0, 255)}.{rng.randint(1, 254)}"
        with socket.socket() as s:
            try:
                s.bind((ip, port))
            except OSError:
                continue
            return ip
    raise RuntimeError(f"no loopback address with a free port {port} found")


# --- ADS --------------------------------------------------------------------------------------------------
def _ads_handler_class() -> type:
    from pyads.testserver import AdvancedHandler
    from pyads.testserver.handler import AmsResponseData

    class SafeAdvancedHandler(AdvancedHandler):
        def handle_request(self, request: Any) -> Any:
            try:
                return super().handle_request(request)
            except KeyError:
                state = struct.unpack("<H", request.ams_header.state_flags)[0] | 0x0001
                command = struct.unpack("<H", request.ams_header.command_id)[0]
                # read and read-write answers carry a length after the result code; the client expects both
                data = struct.pack("<II", ADS_SYMBOL_NOT_FOUND, 0) if command in (_ADS_READ, _ADS_READWRITE) \
                    else struct.pack("<I", ADS_SYMBOL_NOT_FOUND)
                return AmsResponseData(struct.pack("<H", state), request.ams_header.error_code, data)

    return SafeAdvancedHandler


def ads_variable(name: str, type_text: str, value: Any) -> Any:
    """A pyads ``PLCVariable`` holding ``value`` (canonical form) of an IEC type."""
    from pyads import constants
    from pyads.testserver import PLCVariable

    t = parse_type(type_text)
    ads_type = {"?": constants.ADST_BIT, "b": constants.ADST_INT8, "B": constants.ADST_UINT8,
                "h": constants.ADST_INT16, "H": constants.ADST_UINT16, "i": constants.ADST_INT32,
                "I": constants.ADST_UINT32, "q": constants.ADST_INT64, "Q": constants.ADST_UINT64,
                "f": constants.ADST_REAL32, "d": constants.ADST_REAL64, "s": constants.ADST_STRING}[t.fmt]
    return PLCVariable(name, t.pack(t.coerce(value)), ads_type, t.name)


def start_ads_server(variables: list[Any], ip: str = "127.0.0.1", port: int = 48898) -> tuple[Any, Any]:
    """Start an AdsTestServer (thread) with a 1808-safe handler; returns ``(server, handler)``."""
    handler = _ads_handler_class()()
    for var in variables:
        handler.add_variable(var)
    return restart_ads_server(handler, ip, port), handler


def restart_ads_server(handler: Any, ip: str = "127.0.0.1", port: int = 48898) -> Any:
    from pyads.testserver import AdsTestServer

    deadline = time.monotonic() + 5.0
    while True:
        try:
            server = AdsTestServer(handler=handler, logging=False, ip_address=ip, port=port)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
    server.start()
    time.sleep(0.2)
    return server


# --- Modbus -----------------------------------------------------------------------------------------------
class ModbusPeer:
    """A pymodbus simulator server with separate coil / discrete / holding / input blocks of ``size`` each."""

    def __init__(self, port: int | None = None, size: int = 200, device_id: int = 1) -> None:
        self.port = port or free_port()
        self.size = size
        self.device_id = device_id
        self._server: Any = None
        self._task: asyncio.Task[Any] | None = None
        self._device: Any = None

    async def start(self) -> None:
        from pymodbus.server import ModbusTcpServer
        from pymodbus.simulator import DataType, SimData, SimDevice

        if self._device is None:
            n = self.size
            self._device = SimDevice(id=self.device_id, simdata=(
                [SimData(0, count=n, values=False, datatype=DataType.BITS)],
                [SimData(0, count=n, values=False, datatype=DataType.BITS)],
                [SimData(0, count=n, values=0, datatype=DataType.REGISTERS)],
                [SimData(0, count=n, values=0, datatype=DataType.REGISTERS)]))
        self._server = ModbusTcpServer(self._device, address=("127.0.0.1", self.port))
        self._task = asyncio.create_task(self._server.serve_forever())
        for _ in range(100):
            if getattr(self._server, "transport", None) is not None:
                break
            await asyncio.sleep(0.02)

    async def stop(self) -> None:
        if self._server is not None:
            await self._server.shutdown()
            self._server = None
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
            self._task = None


# --- OPC UA -----------------------------------------------------------------------------------------------
def _node_id(name: str, ns: int) -> Any:
    from asyncua import ua

    return ua.NodeId(name, ns)  # type: ignore[arg-type]


class OpcuaPeer:
    """An asyncua server with variables under one object; node ids ``ns=<idx>;s=<name>``."""

    def __init__(self, variables: dict[str, tuple[Any, str]], port: int | None = None) -> None:
        """``variables``: name -> (initial value, asyncua VariantType name, e.g. "Float")."""
        self.port = port or free_port()
        self.endpoint = f"opc.tcp://127.0.0.1:{self.port}/deepbuilder/"
        self.variables = variables
        self.ns = 2
        self._server: Any = None
        self._values: dict[str, Any] = {}

    async def start(self) -> None:
        from asyncua import Server, ua

        server = Server()
        await server.init()
        server.set_endpoint(self.endpoint)
        self.ns = await server.register_namespace("urn:deepbuilder:peer")
        obj = await server.nodes.objects.add_object(self.ns, "PLC")
        for name, (value, vt) in self.variables.items():
            current = self._values.get(name, value)
            node = await obj.add_variable(_node_id(name, self.ns), name,
                                          ua.Variant(current, getattr(ua.VariantType, vt)))
            await node.set_writable()
        await server.start()
        self._server = server

    async def read(self, name: str) -> Any:
        return await self._server.get_node(_node_id(name, self.ns)).read_value()

    async def stop(self) -> None:
        if self._server is not None:
            for name in self.variables:
                self._values[name] = await self.read(name)
            await self._server.stop()
            self._server = None
