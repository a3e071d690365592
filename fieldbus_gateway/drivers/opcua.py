"""OPC UA through asyncua. Names map to node ids (``address``; default ``ns=2;s=<name>``).

Types are looked up from each node (its DataType and, for arrays, its current value's length); written
values are wrapped in a ``ua.Variant`` of the node's own variant type (a plain Python float written to a
Float node fails with BadTypeMismatch).
"""

from __future__ import annotations

import contextlib
import datetime as dt
from typing import Any

from asyncua import Client, Node, ua
from asyncua.ua.uaerrors import BadNodeIdUnknown, UaStatusCodeError

from fieldbus_gateway.config import OpcuaDriverConfig
from fieldbus_gateway.drivers.base import Driver, ReadResult, Variable
from fieldbus_gateway.errors import ConnectionLost, PlcError
from fieldbus_gateway.traffic import TrafficLog
from fieldbus_gateway.types import IecType, parse_type

VT = ua.VariantType
#: OPC UA built-in type -> IEC type; and back for writing.
_TO_IEC = {VT.Boolean: "BOOL", VT.SByte: "SINT", VT.Byte: "USINT", VT.Int16: "INT", VT.UInt16: "UINT",
           VT.Int32: "DINT", VT.UInt32: "UDINT", VT.Int64: "LINT", VT.UInt64: "ULINT", VT.Float: "REAL",
           VT.Double: "LREAL", VT.String: "STRING(255)", VT.DateTime: "DATE"}
_FROM_IEC = {"BOOL": VT.Boolean, "SINT": VT.SByte, "USINT": VT.Byte, "BYTE": VT.Byte, "INT": VT.Int16,
             "UINT": VT.UInt16, "WORD": VT.UInt16, "DINT": VT.Int32, "UDINT": VT.UInt32, "DWORD": VT.UInt32,
             "LINT": VT.Int64, "ULINT": VT.UInt64, "REAL": VT.Float, "LREAL": VT.Double, "STRING": VT.String,
             "TIME": VT.UInt32, "DATE": VT.DateTime}


class OpcuaDriver(Driver):
    kind = "opcua"

    def __init__(self, name: str, config: OpcuaDriverConfig, traffic: TrafficLog) -> None:
        super().__init__(name, config, traffic)
        self.cfg = config
        self._client: Client | None = None
        self._nodes: dict[str, Node] = {}
        self._variant: dict[str, ua.VariantType] = {}

    def _node_id(self, var: Variable) -> str:
        return var.address or f"ns=2;s={var.name}"

    async def _connect(self) -> None:
        client = Client(self.cfg.endpoint, timeout=self.cfg.timeout_s)
        client.session_timeout = 30_000
        try:
            await client.connect()
        except Exception as exc:
            raise ConnectionLost(f"no OPC UA server at {self.cfg.endpoint}: {exc}") from exc
        self._client = client
        self._nodes = {v.name: client.get_node(self._node_id(v)) for v in self.variables}

    async def _close(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            with contextlib.suppress(Exception):
                await client.disconnect()

    async def _lookup_types(self, variables: list[Variable]) -> dict[str, IecType]:
        found: dict[str, IecType] = {}
        for var in variables:
            node = self._nodes[var.name]
            try:
                vt = await node.read_data_type_as_variant_type()
                value = await node.read_value()
            except BadNodeIdUnknown:
                continue
            self._variant[var.name] = vt
            base = _TO_IEC.get(vt)
            if base is None:
                continue
            if var.type is not None and var.type.kind == "string" and vt == VT.String:
                found[var.name] = var.type  # OPC UA strings have no declared length: keep the configured one
                continue
            if var.type is not None and var.type.kind == "time" and vt == VT.UInt32:
                found[var.name] = var.type
                continue
            if isinstance(value, list):
                found[var.name] = parse_type(f"ARRAY[0..{len(value) - 1}] OF {base}")
            else:
                found[var.name] = parse_type(base)
        return found

    def _canonical(self, var: Variable, value: Any) -> Any:
        assert var.type is not None
        if var.type.kind == "date":
            items = value if isinstance(value, list) else [value]
            days = [v.date().isoformat() if isinstance(v, dt.datetime) else v for v in items]
            return days if isinstance(value, list) else days[0]
        return var.type.from_plc(value)

    async def _read(self, variables: list[Variable]) -> list[ReadResult]:
        client = self._client
        if client is None:
            raise ConnectionLost("not connected")
        nodes = [self._nodes[v.name] for v in variables]
        try:
            results = await client.read_attributes(nodes, ua.AttributeIds.Value)
        except (ConnectionError, ua.UaError) as exc:
            raise ConnectionLost(str(exc)) from exc
        out: list[ReadResult] = []
        for var, dv in zip(variables, results, strict=True):
            status = dv.StatusCode
            if status is not None and not status.is_good():
                out.append(PlcError(f"OPC UA {status.name} reading {self._node_id(var)}"))
            elif var.type is None:
                out.append(PlcError(f"the type of {var.name} is unknown (the server did not report it)"))
            else:
                out.append(self._canonical(var, dv.Value.Value if dv.Value is not None else None))
        return out

    def _wrap(self, var: Variable, value: Any) -> ua.DataValue:
        assert var.type is not None
        vt = self._variant.get(var.name) or _FROM_IEC[var.type.base]
        plc = value
        if var.type.kind == "date":
            days = value if isinstance(value, list) else [value]
            stamps = [dt.datetime.fromisoformat(d).replace(tzinfo=dt.UTC) for d in days]
            plc = stamps if isinstance(value, list) else stamps[0]
        return ua.DataValue(ua.Variant(plc, vt))

    async def _write(self, items: list[tuple[Variable, Any]]) -> None:
        client = self._client
        if client is None:
            raise ConnectionLost("not connected")
        try:
            await client.write_values([self._nodes[v.name] for v, _ in items], [self._wrap(v, x) for v, x in items])
        except UaStatusCodeError as exc:
            raise PlcError(f"OPC UA refused the write: {type(exc).__name__}: {exc}") from exc
        except (ConnectionError, ua.UaError) as exc:
            raise ConnectionLost(str(exc)) from exc
