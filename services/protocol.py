"""The worker protocol: length-prefixed orjson frames over a Unix socket pair.

Chosen by measurement (``bench/protocol_transport.py``): a raw Unix socket with orjson
costs well under 0.1 ms per round trip, loopback HTTP about ten times more. The worker's
stdout is never used (pybullet prints to it from C).

Frames, each ``!I`` length then an orjson document:

- request (manager -> worker): ``{"id": int, "cmd": str, "args": {...}}``. Commands whose
  name starts with ``_`` belong to the runtime (``_init``, ``_ping``, ``_exit``); the rest
  are the hosted scene's commands.
- reply (worker -> manager): ``{"id", "ok": true, "result", "health"}`` or
  ``{"id", "ok": false, "error": {"type", "message", "traceback"}, "health"}``; ``health``
  is the scene's fault reason after the command, or null.
- heartbeat (worker -> manager, unsolicited): ``{"hb": seq, "rss": bytes, "busy": bool}``.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import orjson

HEADER = struct.Struct("!I")
#: largest frame either side accepts (a 640 x 480 image as a list is far below this)
MAX_FRAME = 64 * 1024 * 1024
_OPTS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


class ProtocolError(Exception):
    """A malformed or oversized frame: the connection is no longer usable."""


class WorkerGone(Exception):
    """The worker closed its end (it exited or was killed) before replying."""


class WorkerError(Exception):
    """A command failed inside the worker; carries the worker's exception type and traceback."""

    def __init__(self, type_: str, message: str, traceback: str) -> None:
        super().__init__(f"{type_}: {message}")
        self.type = type_
        self.message = message
        self.traceback = traceback


def _fallback(obj: Any) -> Any:
    """What orjson's numpy support refuses: non-contiguous arrays (views, transposes) and numpy scalars."""
    if isinstance(obj, np.ndarray):
        return np.ascontiguousarray(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"expected JSON-able data or numpy arrays, got {type(obj).__name__}")


def encode(obj: Any) -> bytes:
    """One frame: header plus orjson body (numpy arrays allowed, contiguous or not)."""
    body = orjson.dumps(obj, default=_fallback, option=_OPTS)
    if len(body) > MAX_FRAME:
        raise ProtocolError(f"expected a frame of at most {MAX_FRAME} bytes, got {len(body)}")
    return HEADER.pack(len(body)) + body


def _check_size(n: int) -> None:
    if n > MAX_FRAME:
        raise ProtocolError(f"expected a frame of at most {MAX_FRAME} bytes, got a header saying {n}")


# --------------------------------------------------------------------------- blocking side (worker)


class BlockingChannel:
    """Blocking frame I/O on a socket; ``send`` is thread-safe (replies and heartbeats share it)."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self._send_lock = threading.Lock()

    def send(self, obj: Any) -> None:
        data = encode(obj)
        with self._send_lock:
            self.sock.sendall(data)

    def _read_exact(self, n: int) -> bytes | None:
        data = self.sock.recv(n, socket.MSG_WAITALL)  # one call for the whole frame on a blocking socket
        if len(data) == n:
            return data
        buf = bytearray(data)
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                return None
            buf += chunk
        return bytes(buf)

    def recv(self) -> Any | None:
        """Next frame, or ``None`` on end of file."""
        head = self._read_exact(HEADER.size)
        if head is None:
            return None
        (n,) = HEADER.unpack(head)
        _check_size(n)
        body = self._read_exact(n)
        if body is None:
            return None
        return orjson.loads(body)


# --------------------------------------------------------------------------- asyncio side (manager)


async def read_frame(reader: asyncio.StreamReader) -> Any | None:
    """Next frame from an asyncio stream, or ``None`` on end of file."""
    try:
        head = await reader.readexactly(HEADER.size)
        (n,) = HEADER.unpack(head)
        _check_size(n)
        body = await reader.readexactly(n)
    except asyncio.IncompleteReadError:
        return None
    return orjson.loads(body)


class AsyncWorkerConnection:
    """The manager's end of one worker's socket: requests by id, replies matched to futures,
    heartbeats handed to ``on_heartbeat``. ``closed`` is set when the worker's end closes."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 on_heartbeat: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.reader = reader
        self.writer = writer
        self.on_heartbeat = on_heartbeat
        self.closed = asyncio.Event()
        self.last_heartbeat = time.monotonic()
        self._ids = itertools.count(1)
        self._pending: dict[int, asyncio.Future[dict[str, Any]]] = {}
        self._task = asyncio.get_running_loop().create_task(self._read_loop())

    @classmethod
    async def open(cls, sock: socket.socket,
                   on_heartbeat: Callable[[dict[str, Any]], None] | None = None) -> AsyncWorkerConnection:
        reader, writer = await asyncio.open_unix_connection(sock=sock, limit=MAX_FRAME + HEADER.size)
        return cls(reader, writer, on_heartbeat)

    async def _read_loop(self) -> None:
        try:
            while True:
                frame = await read_frame(self.reader)
                if frame is None:
                    break
                if "hb" in frame:
                    self.last_heartbeat = time.monotonic()
                    if self.on_heartbeat is not None:
                        self.on_heartbeat(frame)
                    continue
                fut = self._pending.pop(frame.get("id", -1), None)
                if fut is not None and not fut.done():
                    fut.set_result(frame)
        except (ProtocolError, orjson.JSONDecodeError, ConnectionError, OSError):
            pass
        finally:
            self.closed.set()
            for fut in self._pending.values():
                if not fut.done():
                    fut.set_exception(WorkerGone("the worker closed its socket before replying"))
            self._pending.clear()

    async def request(self, cmd: str, args: dict[str, Any] | None = None,
                      timeout: float | None = None) -> dict[str, Any]:
        """Send one request and wait for its reply frame (raises ``TimeoutError``, ``WorkerGone``)."""
        if self.closed.is_set():
            raise WorkerGone("the worker's socket is closed")
        rid = next(self._ids)
        fut: asyncio.Future[dict[str, Any]] = asyncio.get_running_loop().create_future()
        self._pending[rid] = fut
        try:
            self.writer.write(encode({"id": rid, "cmd": cmd, "args": args or {}}))
            if self.writer.transport.get_write_buffer_size() > 1 << 20:
                await self.writer.drain()
            return await asyncio.wait_for(fut, timeout)
        finally:
            self._pending.pop(rid, None)

    async def call(self, cmd: str, args: dict[str, Any] | None = None,
                   timeout: float | None = None) -> tuple[Any, str | None]:
        """Request and unwrap: return ``(result, health)`` or raise :class:`WorkerError`."""
        reply = await self.request(cmd, args, timeout)
        if reply.get("ok"):
            return reply.get("result"), reply.get("health")
        err = reply.get("error") or {}
        raise WorkerError(str(err.get("type", "Error")), str(err.get("message", "")), str(err.get("traceback", "")))

    async def close(self) -> None:
        self.writer.close()
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await self._task
