"""Beckhoff ADS (TwinCAT 2/3) through pyads.

pyads connections are not thread-safe and block: every call runs on one dedicated worker thread (and
the base class's lock keeps it to one request at a time). Types come from the PLC's symbol table
(``ADSIGRP_SYM_INFOBYNAMEEX``); handles are cached per connection and dropped on reconnect. pyads has no
reconnect of its own: the supervisor closes and reopens the connection with back-off.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pyads

from fieldbus_gateway.config import AdsDriverConfig
from fieldbus_gateway.drivers.base import Driver, ReadResult, Variable
from fieldbus_gateway.errors import ConnectionLost, PlcError, TypeMismatch
from fieldbus_gateway.traffic import TrafficLog
from fieldbus_gateway.types import IecType, parse_type

#: ADS errors that mean "the link is gone" rather than "the PLC refused this request".
#: Batches of at least this many variables are read with one ADS sum request.
SUM_READ_MIN = 4
_LINK_ERRORS = {6, 7, 1792, 1793, 1861, 1862, 1863, 1864, 0x749, 0x274C, 0x274D}


class AdsDriver(Driver):
    kind = "ads"

    def __init__(self, name: str, config: AdsDriverConfig, traffic: TrafficLog) -> None:
        super().__init__(name, config, traffic)
        self.cfg = config
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"ads-{name}")
        self._conn: pyads.Connection | None = None
        self._ctypes: dict[str, Any] = {}
        self._handles: dict[str, int] = {}

    async def _call(self, fn: Any, *args: Any) -> Any:
        return await asyncio.get_running_loop().run_in_executor(self._pool, fn, *args)

    # --- thread side -----------------------------------------------------------------------------------
    def _open_sync(self) -> None:
        conn = pyads.Connection(self.cfg.ams_net_id, self.cfg.ams_port, self.cfg.ip_address)
        conn.open()
        conn.set_timeout(int(self.cfg.timeout_s * 1000))
        try:
            conn.read_state()
        except pyads.ADSError as exc:
            conn.close()
            raise ConnectionLost(f"no answer from {self.cfg.ip_address} ({exc})") from exc
        self._conn = conn

    def _close_sync(self) -> None:
        conn, self._conn = self._conn, None
        self._handles.clear()
        if conn is not None:
            with contextlib.suppress(Exception):
                conn.close()

    def _symbol(self, var: Variable) -> str:
        return var.address or var.name

    def _plc_type(self, var: Variable) -> Any:
        if var.type is None:
            raise PlcError(f"the type of {var.name} is unknown (the PLC did not report it)")
        t = var.type
        if t.kind == "string":  # STRING(N) and arrays of it as raw bytes: N+1 per element, zero-padded
            return pyads.PLCTYPE_BYTE * t.byte_size
        elem: Any = {"?": pyads.PLCTYPE_BOOL, "b": pyads.PLCTYPE_SINT, "B": pyads.PLCTYPE_USINT,
                     "h": pyads.PLCTYPE_INT, "H": pyads.PLCTYPE_UINT, "i": pyads.PLCTYPE_DINT,
                     "I": pyads.PLCTYPE_UDINT, "q": pyads.PLCTYPE_LINT, "Q": pyads.PLCTYPE_ULINT,
                     "f": pyads.PLCTYPE_REAL, "d": pyads.PLCTYPE_LREAL}[t.fmt]
        return elem * t.count if t.count else elem

    def _guard(self, exc: pyads.ADSError, what: str) -> Exception:
        code = getattr(exc, "err_code", None)
        if code in _LINK_ERRORS:
            return ConnectionLost(f"ADS {code}: {exc}")
        if code == 1808:
            return PlcError(f"the PLC has no symbol {what!r} (ADS 1808)")
        return PlcError(f"ADS error {code} for {what}: {exc}")

    def _handle(self, conn: pyads.Connection, symbol: str) -> int:
        handle = self._handles.get(symbol)
        if handle is None:
            handle = conn.get_handle(symbol)
            self._handles[symbol] = handle
        return handle

    def _read_sync(self, variables: list[Variable]) -> list[ReadResult]:
        conn = self._conn
        if conn is None:
            raise ConnectionLost("not connected")
        if len(variables) >= SUM_READ_MIN and all(v.type is not None and not (v.type.kind == "string" and v.type.count)
                                                  for v in variables):
            summed = self._sum_read(conn, variables)
            if summed is not None:
                return summed
        out: list[ReadResult] = []
        for var in variables:
            symbol = self._symbol(var)
            try:
                plc_type = self._plc_type(var)
                raw = conn.read_by_name("", plc_type, handle=self._handle(conn, symbol))
            except pyads.ADSError as exc:
                self._handles.pop(symbol, None)  # a re-downloaded PLC program invalidates handles
                err = self._guard(exc, symbol)
                if isinstance(err, ConnectionLost):
                    raise err from exc
                out.append(err)
                continue
            except PlcError as exc:
                out.append(exc)
                continue
            out.append(self._decode(var, raw))
        return out

    @staticmethod
    def _decode(var: Variable, raw: Any) -> Any:
        assert var.type is not None
        if var.type.kind == "string" and not isinstance(raw, str):
            return var.type.unpack(bytes(raw))
        return var.type.from_plc(list(raw) if isinstance(raw, list | ctypes.Array) else raw)

    def _sum_read(self, conn: pyads.Connection, variables: list[Variable]) -> list[ReadResult] | None:
        """One ADS sum request (ADSIGRP_SUMUP_READ) for a batch; None to fall back to item by item."""
        symbols = list(dict.fromkeys(self._symbol(v) for v in variables))
        try:
            data = conn.read_list_by_name(symbols, cache_symbol_info=True)
        except pyads.ADSError as exc:
            err = self._guard(exc, ", ".join(symbols))
            if isinstance(err, ConnectionLost):
                raise err from exc
            return None  # e.g. one unknown symbol: item by item tells which
        out: list[ReadResult] = []
        for var in variables:
            raw = data.get(self._symbol(var))
            if raw is None or (isinstance(raw, str) and var.type is not None and var.type.kind != "string"):
                return None  # a per-item error text from the sum read
            out.append(self._decode(var, raw))
        return out

    def _write_sync(self, items: list[tuple[Variable, Any]]) -> None:
        conn = self._conn
        if conn is None:
            raise ConnectionLost("not connected")
        for var, value in items:
            symbol = self._symbol(var)
            assert var.type is not None
            plc_value, plc_type = var.type.to_plc(value), self._plc_type(var)
            if var.type.kind == "string":
                plc_value = list(var.type.pack(value))
            try:
                conn.write_by_name("", plc_value, plc_type, handle=self._handle(conn, symbol))
            except pyads.ADSError as exc:
                self._handles.pop(symbol, None)
                raise self._guard(exc, symbol) from exc

    def _lookup_sync(self, variables: list[Variable]) -> dict[str, IecType]:
        conn = self._conn
        if conn is None:
            raise ConnectionLost("not connected")
        found: dict[str, IecType] = {}
        for var in variables:
            try:
                info = conn.get_symbol(self._symbol(var))
                found[var.name] = parse_type(info.symbol_type)
            except pyads.ADSError as exc:
                err = self._guard(exc, self._symbol(var))
                if isinstance(err, ConnectionLost):
                    raise err from exc
            except TypeMismatch:
                pass  # a type we do not map (a struct): keep the configured one
        return found

    # --- async side ----------------------------------------------------------------------------------
    async def _connect(self) -> None:
        await self._call(self._open_sync)

    async def _close(self) -> None:
        await self._call(self._close_sync)

    async def _lookup_types(self, variables: list[Variable]) -> dict[str, IecType]:
        result: dict[str, IecType] = await self._call(self._lookup_sync, variables)
        return result

    async def _read(self, variables: list[Variable]) -> list[ReadResult]:
        result: list[ReadResult] = await self._call(self._read_sync, variables)
        return result

    async def _write(self, items: list[tuple[Variable, Any]]) -> None:
        await self._call(self._write_sync, items)

    async def stop(self) -> None:
        await super().stop()
        self._pool.shutdown(wait=False)
