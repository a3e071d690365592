"""The gateway core: the symbol table, the drivers, batch reads and writes, and subscriptions."""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import logging
from collections import defaultdict
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram

from fieldbus_gateway.config import GatewayConfig, Settings
from fieldbus_gateway.drivers import Driver, Variable, make_driver
from fieldbus_gateway.drivers.base import cancel_until_done
from fieldbus_gateway.errors import OutOfLimits, PlcError, PlcUnavailable, ReadOnly, TypeMismatch, UnknownVariable
from fieldbus_gateway.traffic import TrafficLog
from fieldbus_gateway.types import IecType, parse_type
from services.errors import DeepbuilderError

logger = logging.getLogger(__name__)


def now_iso() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def reading(var: Variable, value: Any) -> dict[str, Any]:
    return {"name": var.name, "value": value, "type": var.type.name if var.type else None,
            "timestamp": now_iso(), "quality": "good"}


def error_item(name: str, exc: DeepbuilderError) -> dict[str, Any]:
    return {"name": name, "status": exc.status, "error": exc.code, "detail": exc.detail}


class Gateway:
    def __init__(self, config: GatewayConfig, settings: Settings) -> None:
        self.settings = settings
        self.traffic = TrafficLog(settings.traffic_size)
        self.drivers: dict[str, Driver] = {}
        for name, dcfg in config.drivers.items():
            if dcfg.kind == "sim" and settings.time_scale is not None:
                dcfg = dcfg.model_copy(update={"time_scale": settings.time_scale})
            self.drivers[name] = make_driver(name, dcfg, self.traffic)
        self.variables: dict[str, Variable] = {}
        for vc in config.variables:
            assert vc.driver is not None
            self.variables[vc.name] = Variable(
                name=vc.name, driver=vc.driver, type=parse_type(vc.type) if vc.type else None, access=vc.access,
                min=vc.min, max=vc.max, unit=vc.unit, description=vc.description, address=vc.address or "")
        self.hub = SubscriptionHub(self)

    def attach_metrics(self, registry: CollectorRegistry) -> None:
        """PLC operation latency and outcomes per driver, on the app's /metrics."""
        latency = Histogram("deepbuilder_plc_request_seconds", "PLC operation latency", ["driver", "op"],
                            buckets=(0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.05, 0.25, 1, 5), registry=registry)
        outcomes = Counter("deepbuilder_plc_requests_total", "PLC operations", ["driver", "op", "outcome"],
                           registry=registry)

        def observe(driver: str, op: str, seconds: float, outcome: str) -> None:
            outcomes.labels(driver, op, outcome).inc()
            if outcome == "ok":
                latency.labels(driver, op).observe(seconds)

        for driver in self.drivers.values():
            driver.observer = observe

    async def start(self) -> None:
        by_driver = self._by_driver(list(self.variables.values()))
        await asyncio.gather(*(d.start(by_driver.get(n, [])) for n, d in self.drivers.items()))

    async def stop(self) -> None:
        await self.hub.stop()
        await asyncio.gather(*(d.stop() for d in self.drivers.values()), return_exceptions=True)

    def health(self) -> dict[str, Any]:
        drivers = {n: d.health() for n, d in self.drivers.items()}
        down = sorted(n for n, d in self.drivers.items() if not d.connected)
        return {"drivers": drivers, "unreachable": down, "degraded": bool(down)}

    # --- look-ups ------------------------------------------------------------------------------------
    def variable(self, name: str) -> Variable:
        var = self.variables.get(name)
        if var is None:
            raise UnknownVariable(f"expected a declared variable name (GET /variables lists them), got {name!r}")
        return var

    def _by_driver(self, variables: list[Variable]) -> dict[str, list[Variable]]:
        groups: dict[str, list[Variable]] = defaultdict(list)
        for var in variables:
            groups[var.driver].append(var)
        return groups

    # --- reads ---------------------------------------------------------------------------------------
    async def read_one(self, name: str) -> dict[str, Any]:
        var = self.variable(name)
        value = (await self.drivers[var.driver].read([var]))[0]
        if isinstance(value, PlcError):
            raise value
        return reading(var, value)

    async def read_many(self, names: list[str]) -> list[dict[str, Any]]:
        """A status per item; one driver's failure does not spoil the others' items."""
        items: list[dict[str, Any] | None] = [None] * len(names)
        wanted: dict[str, list[tuple[int, Variable]]] = defaultdict(list)
        for i, name in enumerate(names):
            var = self.variables.get(name)
            if var is None:
                items[i] = error_item(name, UnknownVariable(f"unknown variable {name!r}"))
            else:
                wanted[var.driver].append((i, var))

        async def one_driver(driver: str, pairs: list[tuple[int, Variable]]) -> None:
            try:
                values = await self.drivers[driver].read([v for _, v in pairs])
            except DeepbuilderError as exc:
                for i, var in pairs:
                    items[i] = error_item(var.name, exc)
                return
            for (i, var), value in zip(pairs, values, strict=True):
                items[i] = error_item(var.name, value) if isinstance(value, PlcError) else \
                    {**reading(var, value), "status": 200}

        await asyncio.gather(*(one_driver(d, p) for d, p in wanted.items()))
        return [item for item in items if item is not None]

    # --- writes --------------------------------------------------------------------------------------
    def validate(self, name: str, value: Any, *, lenient: bool = False) -> tuple[Variable, Any]:
        var = self.variable(name)
        if not var.writable:
            raise ReadOnly(f"{name} is read-only (access 'r'); expected one of the 'rw' variables")
        if var.type is None:
            raise self.drivers[var.driver].unavailable() if not self.drivers[var.driver].connected else \
                TypeMismatch(f"the type of {name} is unknown: the PLC did not report it")
        canonical = var.type.coerce(value, lenient=lenient)
        _check_limits(var, canonical)
        return var, canonical

    def validate_batch(self, items: list[tuple[str, Any]], *, lenient: bool = False
                       ) -> tuple[list[tuple[Variable, Any]], list[dict[str, Any]]]:
        """Validate every item; returns the checked items and a status per item (200 = would be written)."""
        checked: list[tuple[Variable, Any]] = []
        statuses: list[dict[str, Any]] = []
        for name, value in items:
            try:
                checked.append(self.validate(name, value, lenient=lenient))
                statuses.append({"name": name, "status": 200})
            except DeepbuilderError as exc:
                statuses.append(error_item(name, exc))
        if all(s["status"] == 200 for s in statuses):
            for driver, pairs in self._group(checked).items():
                try:
                    self.drivers[driver].check_write(pairs)
                except DeepbuilderError as exc:
                    names = {v.name for v, _ in pairs}
                    statuses = [error_item(s["name"], exc) if s["name"] in names else s for s in statuses]
        return checked, statuses

    def _group(self, items: list[tuple[Variable, Any]]) -> dict[str, list[tuple[Variable, Any]]]:
        groups: dict[str, list[tuple[Variable, Any]]] = defaultdict(list)
        for var, value in items:
            groups[var.driver].append((var, value))
        return groups

    async def write_checked(self, checked: list[tuple[Variable, Any]]) -> list[dict[str, Any]]:
        """Write validated items, driver by driver; a status per item."""
        result: dict[str, dict[str, Any]] = {}

        async def one_driver(driver: str, pairs: list[tuple[Variable, Any]]) -> None:
            try:
                await self.drivers[driver].write(pairs)
            except DeepbuilderError as exc:
                for var, _ in pairs:
                    result[var.name] = error_item(var.name, exc)
                return
            for var, value in pairs:
                result[var.name] = {"name": var.name, "status": 200, "value": value}
            self.hub.poke(driver)

        await asyncio.gather(*(one_driver(d, p) for d, p in self._group(checked).items()))
        return [result[v.name] for v, _ in checked]

    async def write_one(self, name: str, value: Any) -> dict[str, Any]:
        var, canonical = self.validate(name, value)
        self.drivers[var.driver].check_write([(var, canonical)])
        await self.drivers[var.driver].write([(var, canonical)])
        self.hub.poke(var.driver)
        return reading(var, canonical)


def _check_limits(var: Variable, value: Any) -> None:
    if var.min is None and var.max is None:
        return
    assert var.type is not None
    if var.type.kind not in ("int", "float", "time"):
        return
    for v in value if isinstance(value, list) else [value]:
        if (var.min is not None and v < var.min) or (var.max is not None and v > var.max):
            lo = "-inf" if var.min is None else f"{var.min:g}"
            hi = "inf" if var.max is None else f"{var.max:g}"
            raise OutOfLimits(f"expected {var.name} within [{lo}, {hi}] {var.unit}".rstrip() + f", got {v!r}")


def change_key(value: Any) -> Any:
    """A comparable form of a read result (lists as tuples, errors as their text, unavailable as None)."""
    if isinstance(value, PlcError):
        return ("error", value.detail)
    return tuple(value) if isinstance(value, list) else value


class Subscriber:
    def __init__(self, names: list[str]) -> None:
        self.names = set(names)
        self.queue: asyncio.Queue[dict[str, Any]] = asyncio.Queue(maxsize=1000)
        #: What this subscriber was last sent, per name (seeded by its snapshot): no duplicates.
        self.last: dict[str, Any] = {}

        #: Changes seen before the snapshot was sent (latest per name), replayed by :meth:`seed`.
        self.pending: dict[str, tuple[dict[str, Any], Any]] | None = {}

    def offer(self, item: dict[str, Any], key: Any) -> None:
        name = item["name"]
        if self.pending is not None:
            self.pending[name] = (item, key)
            return
        if name in self.last and self.last[name] == key:
            return
        self.last[name] = key
        try:
            self.queue.put_nowait(item)
        except asyncio.QueueFull:
            logger.warning("subscriber queue full; dropping %s", name)

    def seed(self, items: list[dict[str, Any]]) -> None:
        """The snapshot was sent: remember it and replay any later change seen meanwhile."""
        for item in items:
            self.last[item["name"]] = change_key(item.get("value")) if item.get("status", 200) == 200 else None
        pending, self.pending = self.pending or {}, None
        for item, key in pending.values():
            self.offer(item, key)


class SubscriptionHub:
    """Polls each driver's subscribed variables and pushes changes to every subscriber's queue."""

    def __init__(self, gateway: Gateway) -> None:
        self.gateway = gateway
        self.subscribers: set[Subscriber] = set()
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self._last: dict[str, Any] = {}
        self._wake: dict[str, asyncio.Event] = defaultdict(asyncio.Event)

    def add(self, names: list[str]) -> Subscriber:
        sub = Subscriber(names)
        self.subscribers.add(sub)
        for name in names:
            driver = self.gateway.variables[name].driver
            if driver not in self._tasks or self._tasks[driver].done():
                self._tasks[driver] = asyncio.create_task(self._poll(driver), name=f"poll-{driver}")
        return sub

    def remove(self, sub: Subscriber) -> None:
        self.subscribers.discard(sub)

    def poke(self, driver: str) -> None:
        """Poll now (a write just happened)."""
        if driver in self._tasks:
            self._wake[driver].set()

    async def stop(self) -> None:
        await cancel_until_done(self._tasks.values())
        for task in self._tasks.values():
            if not task.cancelled() and task.exception() is not None:
                logger.warning("subscription poll %s ended with %r", task.get_name(), task.exception())

    def _wanted(self, driver: str) -> list[Variable]:
        names = set().union(*(s.names for s in self.subscribers)) if self.subscribers else set()
        return [v for n in sorted(names) if (v := self.gateway.variables[n]).driver == driver]

    def _publish(self, item: dict[str, Any], key: Any) -> None:
        for sub in list(self.subscribers):
            if item["name"] in sub.names:
                sub.offer(item, key)

    async def _poll(self, driver_name: str) -> None:
        driver = self.gateway.drivers[driver_name]
        wake = self._wake[driver_name]
        while True:
            wanted = self._wanted(driver_name)
            if not wanted:
                return
            try:
                values: list[Any] = await driver.read(wanted, quiet=True)
            except PlcUnavailable:
                values = [None] * len(wanted)
            except Exception:
                logger.exception("poll of %s failed", driver_name)
                values = [None] * len(wanted)
            for var, value in zip(wanted, values, strict=True):
                key = None if value is None else change_key(value)
                if var.name in self._last and self._last[var.name] == key:
                    continue
                self._last[var.name] = key
                if value is None or isinstance(value, PlcError):
                    self._publish({"event": "change", "name": var.name, "value": None,
                                   "type": var.type.name if var.type else None,
                                   "timestamp": now_iso(), "quality": "bad"}, key)
                else:
                    self._publish({"event": "change", **reading(var, value)}, key)
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(driver.config.poll_interval_s):
                    await wake.wait()
            wake.clear()


__all__ = ["Gateway", "IecType"]
