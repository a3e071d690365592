"""Lifecycle and watchdog events, kept in a bounded log with increasing sequence numbers."""

from __future__ import annotations

import itertools
import logging
import time
from collections import deque
from typing import Any

logger = logging.getLogger(__name__)


class EventLog:
    def __init__(self, capacity: int) -> None:
        self._events: deque[dict[str, Any]] = deque(maxlen=capacity)
        self._seq = itertools.count(1)

    def add(self, kind: str, reason: str, **fields: Any) -> dict[str, Any]:
        event = {"seq": next(self._seq), "time": time.time(), "kind": kind, "reason": reason, **fields}
        self._events.append(event)
        logger.info("event %s: %s %s", kind, reason, {k: v for k, v in fields.items() if v is not None})
        return event

    def since(self, seq: int = 0, limit: int = 1000) -> list[dict[str, Any]]:
        """Events with a sequence number above ``seq``, oldest first, at most ``limit`` (the newest)."""
        found = [e for e in self._events if e["seq"] > seq]
        return found[-limit:] if limit else []
