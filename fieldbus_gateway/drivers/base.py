"""What every driver does: connect, look up types, read and write batches, reconnect with back-off.

A driver runs one request at a time (an asyncio lock; pyads connections are not thread-safe) under a
timeout. A transport failure marks the driver ``unreachable``: its variables answer 503 at once, and a
supervisor task reconnects with exponential back-off until the PLC answers again.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass
from typing import Any, TypeVar

from fieldbus_gateway.errors import ConnectionLost, PlcError, PlcUnavailable
from fieldbus_gateway.traffic import TrafficLog
from fieldbus_gateway.types import IecType
from services.errors import DeepbuilderError

logger = logging.getLogger(__name__)
T = TypeVar("T")
#: how long stop() waits for the supervisor after each cancel before it cancels again (s)
STOP_RECANCEL_S = 0.5

CONNECTING, CONNECTED, UNREACHABLE, STOPPED = "connecting", "connected", "unreachable", "stopped"


async def cancel_until_done(tasks: Iterable[asyncio.Task[Any]]) -> None:
    """Cancel ``tasks`` and wait for them, cancelling again every :data:`STOP_RECANCEL_S` until all have ended:
    Python 3.11's ``asyncio.wait_for`` could swallow a cancel that met its timeout (bpo-42130), and a gateway whose
    shutdown waited on such a task never stopped."""
    pending = set(tasks)
    while pending := {t for t in pending if not t.done()}:
        for task in pending:
            task.cancel()
        await asyncio.wait(pending, timeout=STOP_RECANCEL_S)


@dataclass
class Variable:
    """One declared variable (the gateway's symbol table entry)."""

    name: str
    driver: str
    type: IecType | None
    access: str
    min: float | None
    max: float | None
    unit: str
    description: str
    address: str

    @property
    def writable(self) -> bool:
        return self.access == "rw"


#: One item of a batch read: the canonical value, or the error the PLC gave for that item.
ReadResult = Any | PlcError


class Driver(ABC):
    kind: str = "base"

    def __init__(self, name: str, config: Any, traffic: TrafficLog) -> None:
        self.name = name
        self.config = config
        self.traffic = traffic
        self.variables: list[Variable] = []
        self.state = CONNECTING
        self.last_error = ""
        self.since = time.time()
        self._lock = asyncio.Lock()
        self._down = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        #: Called after every PLC operation with (driver, op, seconds, outcome); the gateway feeds /metrics.
        self.observer: Callable[[str, str, float, str], None] | None = None

    # --- to implement ------------------------------------------------------------------------------
    @abstractmethod
    async def _connect(self) -> None:
        """Open the connection (raise on failure)."""

    @abstractmethod
    async def _close(self) -> None:
        """Close the connection; must not raise."""

    @abstractmethod
    async def _read(self, variables: list[Variable]) -> list[ReadResult]:
        """Read canonical values (raise ConnectionLost/OSError/TimeoutError when the transport fails)."""

    @abstractmethod
    async def _write(self, items: list[tuple[Variable, Any]]) -> None:
        """Write canonical values."""

    async def _lookup_types(self, variables: list[Variable]) -> dict[str, IecType]:
        """Types the PLC reports for these variables (protocols that can tell)."""
        return {}

    def check_write(self, items: list[tuple[Variable, Any]]) -> None:
        """Refuse a batch before anything is written (the sim PLC's interlock); default: accept."""
        return None

    # --- lifecycle ---------------------------------------------------------------------------------
    async def start(self, variables: list[Variable]) -> None:
        """Try to connect once (so types are known before serving), then supervise in the background."""
        self.variables = variables
        await self._try_connect()
        self._task = asyncio.create_task(self._supervise(), name=f"driver-{self.name}")

    async def stop(self) -> None:
        task = self._task
        if task is not None:
            await cancel_until_done([task])
        if task is not None and not task.cancelled() and task.exception() is not None:
            logger.warning("driver %s (%s): its supervisor ended with %r", self.name, self.kind, task.exception())
        self._set_state(STOPPED)
        await self._close()

    def health(self) -> dict[str, Any]:
        return {"kind": self.kind, "state": self.state, "since": self.since, "error": self.last_error or None,
                "variables": len(self.variables)}

    @property
    def connected(self) -> bool:
        return self.state == CONNECTED

    def _set_state(self, state: str, error: str = "") -> None:
        if state != self.state:
            logger.log(logging.WARNING if state == UNREACHABLE else logging.INFO,
                       "driver %s (%s): %s -> %s %s", self.name, self.kind, self.state, state, error)
            self.traffic.plc(self.name, "<", f"state {state} {error}".strip())
            self.state = state
            self.since = time.time()
        self.last_error = error

    async def _try_connect(self) -> bool:
        try:
            async with asyncio.timeout(self.config.timeout_s * 4):
                await self._connect()
            async with asyncio.timeout(self.config.timeout_s * 4):
                found = await self._lookup_types(self.variables)
        except Exception as exc:
            await self._close()
            self._set_state(UNREACHABLE, f"{type(exc).__name__}: {exc}")
            return False
        for var in self.variables:
            plc_type = found.get(var.name)
            if plc_type is not None:
                if var.type is not None and not var.type.same_as(plc_type):
                    logger.warning("%s: config says %s, the PLC says %s; using the PLC's", var.name,
                                   var.type.name, plc_type.name)
                var.type = plc_type
        self._down.clear()
        self._set_state(CONNECTED)
        return True

    def _mark_down(self, exc: BaseException) -> None:
        if self.state == CONNECTED:
            self._set_state(UNREACHABLE, f"{type(exc).__name__}: {exc}")
            self._down.set()

    async def _supervise(self) -> None:
        backoff = self.config.backoff_min_s
        while True:
            if self.state != CONNECTED:
                await asyncio.sleep(backoff)
                async with self._lock:
                    await self._close()
                    ok = await self._try_connect()
                backoff = self.config.backoff_min_s if ok else min(backoff * 2, self.config.backoff_max_s)
                continue
            try:
                async with asyncio.timeout(self.config.probe_interval_s):
                    await self._down.wait()
            except TimeoutError:
                if self.variables and not self._lock.locked():
                    with contextlib.suppress(PlcUnavailable):
                        await self.read(self.variables[:1], quiet=True)

    # --- operations --------------------------------------------------------------------------------
    async def _op(self, op: str, fn: Callable[[], Awaitable[T]]) -> T:
        if self.state != CONNECTED:
            self._observe(op, 0.0, "unavailable")
            raise self.unavailable()
        async with self._lock:
            if self.state != CONNECTED:
                raise self.unavailable()
            started = time.perf_counter()
            try:
                async with asyncio.timeout(self.config.timeout_s):
                    result = await fn()
            except (ConnectionLost, OSError, TimeoutError, EOFError) as exc:
                self._observe(op, time.perf_counter() - started, "link_lost")
                self._mark_down(exc)
                raise self.unavailable() from exc
            except PlcError:
                self._observe(op, time.perf_counter() - started, "plc_error")
                raise
            self._observe(op, time.perf_counter() - started, "ok")
            return result

    def _observe(self, op: str, seconds: float, outcome: str) -> None:
        if self.observer is not None:
            self.observer(self.name, op, seconds, outcome)

    def unavailable(self) -> PlcUnavailable:
        return PlcUnavailable(f"PLC '{self.name}' ({self.kind}) is unreachable ({self.last_error or self.state}); "
                              "the gateway reconnects by itself", extra={"driver": self.name})

    async def read(self, variables: list[Variable], *, quiet: bool = False) -> list[ReadResult]:
        if not quiet:
            self.traffic.plc(self.name, ">", "read " + ", ".join(v.name for v in variables))
        else:
            self.traffic.unlogged_polls += 1
        try:
            values = await self._op("poll" if quiet else "read", lambda: self._read(variables))
        except DeepbuilderError as exc:
            if not quiet:
                self._log_failure(exc)
            raise
        if not quiet:
            pairs = zip(variables, values, strict=True)
            self.traffic.plc(self.name, "<", ", ".join(f"{v.name}={val!r}" for v, val in pairs))
        return values

    async def write(self, items: list[tuple[Variable, Any]]) -> None:
        self.traffic.plc(self.name, ">", "write " + ", ".join(f"{v.name}={val!r}" for v, val in items))
        try:
            await self._op("write", lambda: self._write(items))
        except DeepbuilderError as exc:
            self._log_failure(exc)
            raise
        self.traffic.plc(self.name, "<", "ok")

    def _log_failure(self, exc: DeepbuilderError) -> None:
        """The answer line of a failed exchange (the monitor shows it in red, as an HTTP error)."""
        self.traffic.add("plc", "<", f"{exc.status} {exc.code}: {exc.detail}", driver=self.name, status=exc.status)
