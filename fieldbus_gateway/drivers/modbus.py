"""Modbus TCP through pymodbus (pinned: 3.16.1; its API changes between minor versions).

Addresses are ``table:offset`` with table ``coil``, ``discrete``, ``holding`` or ``input``. Modbus cannot
report types, so the config names them. Registers are big endian; 32/64-bit values span 2/4 registers
(word order per driver), 8-bit types and BOOL take one register, STRING(N) ceil(N/2) registers, arrays
consecutive elements. Reads of neighbouring addresses in one table are merged into one request.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from pymodbus.client import AsyncModbusTcpClient
from pymodbus.exceptions import ConnectionException, ModbusException

from fieldbus_gateway.config import ModbusDriverConfig
from fieldbus_gateway.drivers.base import Driver, ReadResult, Variable
from fieldbus_gateway.errors import ConfigError, ConnectionLost, PlcError
from fieldbus_gateway.traffic import TrafficLog
from fieldbus_gateway.types import IecType

TABLES = ("coil", "discrete", "holding", "input")
MAX_REGS, MAX_BITS, MERGE_GAP = 120, 1000, 8


def parse_address(text: str) -> tuple[str, int]:
    table, _, offset = text.partition(":")
    if table not in TABLES or not offset.isdigit():
        raise ConfigError(f"expected a Modbus address 'coil|discrete|holding|input:<offset>', got {text!r}")
    return table, int(offset)


def element_registers(t: IecType) -> int:
    if t.kind == "string":
        return math.ceil((t.length or 1) / 2)
    return max(1, t.size // 2)


def registers_of(t: IecType) -> int:
    return element_registers(t) * (t.count or 1)


def encode(t: IecType, value: Any, little_words: bool = False) -> list[int]:
    """Canonical value -> registers."""
    if t.count is not None:
        return [r for v in value for r in encode(t.element, v, little_words)]
    n = element_registers(t)
    if t.kind == "string":
        raw = str(value).encode("latin-1", errors="replace").ljust(2 * n, b"\x00")
    elif t.size == 1:
        raw = struct.pack(">h" if t.fmt == "b" else ">H", int(t.to_plc(value)))
    else:
        raw = struct.pack(">" + t.fmt, t.to_plc(value))
    regs = [int.from_bytes(raw[i:i + 2], "big") for i in range(0, 2 * n, 2)]
    return regs[::-1] if little_words and t.kind != "string" else regs


def decode(t: IecType, regs: list[int], little_words: bool = False) -> Any:
    """Registers -> canonical value."""
    if t.count is not None:
        n = element_registers(t)
        return [decode(t.element, regs[i * n:(i + 1) * n], little_words) for i in range(t.count)]
    if little_words and t.kind != "string":
        regs = regs[::-1]
    raw = b"".join(r.to_bytes(2, "big") for r in regs)
    if t.kind == "string":
        return raw.split(b"\x00", 1)[0].decode("latin-1")
    if t.size == 1:
        return t.from_plc(struct.unpack(">h" if t.fmt == "b" else ">H", raw)[0])
    return t.from_plc(struct.unpack(">" + t.fmt, raw)[0])


class ModbusDriver(Driver):
    kind = "modbus"

    def __init__(self, name: str, config: ModbusDriverConfig, traffic: TrafficLog) -> None:
        super().__init__(name, config, traffic)
        self.cfg = config
        self._client: AsyncModbusTcpClient | None = None
        self._little = config.word_order == "little"

    async def start(self, variables: list[Variable]) -> None:
        for var in variables:
            if var.type is None:
                raise ConfigError(f"{var.name}: Modbus cannot report types; expected 'type' in the config")
            table, _ = parse_address(var.address)
            if table in ("coil", "discrete") and var.type.base != "BOOL":
                raise ConfigError(f"{var.name}: a {table} holds BOOL, got type {var.type.name}")
        await super().start(variables)

    async def _connect(self) -> None:
        client = AsyncModbusTcpClient(self.cfg.host, port=self.cfg.port, timeout=self.cfg.timeout_s, retries=0,
                                      reconnect_delay=0)
        if not await client.connect():
            client.close()
            raise ConnectionLost(f"no Modbus server at {self.cfg.host}:{self.cfg.port}")
        self._client = client

    async def _close(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            client.close()

    async def _request(self, table: str, offset: int, count: int) -> list[Any]:
        client = self._client
        if client is None or not client.connected:
            raise ConnectionLost("not connected")
        dev = self.cfg.device_id
        try:
            if table == "coil":
                resp = await client.read_coils(offset, count=count, device_id=dev)
            elif table == "discrete":
                resp = await client.read_discrete_inputs(offset, count=count, device_id=dev)
            elif table == "holding":
                resp = await client.read_holding_registers(offset, count=count, device_id=dev)
            else:
                resp = await client.read_input_registers(offset, count=count, device_id=dev)
        except ConnectionException as exc:
            raise ConnectionLost(str(exc)) from exc
        except ModbusException as exc:
            raise ConnectionLost(str(exc)) from exc
        if resp.isError():
            raise PlcError(f"Modbus exception {getattr(resp, 'exception_code', '?')} reading {table} "
                           f"{offset}..{offset + count - 1}")
        return list(resp.bits[:count]) if table in ("coil", "discrete") else list(resp.registers[:count])

    async def _read(self, variables: list[Variable]) -> list[ReadResult]:
        spans: list[tuple[str, int, int, Variable]] = []
        for var in variables:
            assert var.type is not None
            table, offset = parse_address(var.address)
            size = (var.type.count or 1) if table in ("coil", "discrete") else registers_of(var.type)
            spans.append((table, offset, size, var))
        out: dict[str, ReadResult] = {}
        order = sorted(range(len(spans)), key=lambda i: (spans[i][0], spans[i][1]))
        group: list[int] = []

        async def flush() -> None:
            if not group:
                return
            table, start = spans[group[0]][0], spans[group[0]][1]
            end = max(spans[i][1] + spans[i][2] for i in group)
            try:
                data = await self._request(table, start, end - start)
            except PlcError as exc:
                if len(group) == 1:
                    out[spans[group[0]][3].name] = exc
                else:  # one bad address in a merged span: ask item by item
                    for i in group:
                        t, o, n, v = spans[i]
                        try:
                            out[v.name] = self._value(v, t, await self._request(t, o, n))
                        except PlcError as item_exc:
                            out[v.name] = item_exc
                return
            for i in group:
                t, o, n, v = spans[i]
                out[v.name] = self._value(v, t, data[o - start:o - start + n])

        limit = {"coil": MAX_BITS, "discrete": MAX_BITS, "holding": MAX_REGS, "input": MAX_REGS}
        for i in order:
            table, offset, size, _ = spans[i]
            if group:
                g_table, g_start = spans[group[0]][0], spans[group[0]][1]
                g_end = max(spans[j][1] + spans[j][2] for j in group)
                if table != g_table or offset > g_end + MERGE_GAP or offset + size - g_start > limit[table]:
                    await flush()
                    group = []
            group.append(i)
        await flush()
        return [out[v.name] for v in variables]

    def _value(self, var: Variable, table: str, data: list[Any]) -> Any:
        assert var.type is not None
        if table in ("coil", "discrete"):
            bits = [bool(b) for b in data]
            return bits if var.type.count else bits[0]
        return decode(var.type, data, self._little)

    async def _write(self, items: list[tuple[Variable, Any]]) -> None:
        client = self._client
        if client is None or not client.connected:
            raise ConnectionLost("not connected")
        for var, value in items:
            assert var.type is not None
            table, offset = parse_address(var.address)
            try:
                if table == "coil":
                    values = value if isinstance(value, list) else [value]
                    resp = await client.write_coils(offset, [bool(v) for v in values], device_id=self.cfg.device_id)
                elif table == "holding":
                    regs = encode(var.type, value, self._little)
                    resp = await client.write_registers(offset, regs, device_id=self.cfg.device_id)
                else:
                    raise PlcError(f"{var.name}: a Modbus {table} cannot be written")
            except ModbusException as exc:
                raise ConnectionLost(str(exc)) from exc
            if resp.isError():
                raise PlcError(f"Modbus exception {getattr(resp, 'exception_code', '?')} writing {var.name} "
                               f"at {var.address}")
