"""The worker loop: host one scene, answer requests one at a time, heartbeat in a thread.

The first request must be ``_init`` with ``{"scene": "module:Class", "config": {...},
"session_dir": str, "heartbeat_interval_s": float}``. After every scene command the
scene's ``check_health()`` is asked and its reason (or null) rides on the reply as
``health``. A command that raises is answered with the exception's type, message and
traceback, and the worker goes on; the worker ends on end of file of its socket.
"""

from __future__ import annotations

import logging
import os
import threading
import traceback
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from services.errors import DeepbuilderError
from services.protocol import BlockingChannel, ProtocolError
from simulation.worker.scenes import load_scene_class
from simulation.worker.scenes.base import Scene

logger = logging.getLogger(__name__)

_PAGE = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096


def rss_bytes() -> int:
    """This process's resident set size, read from /proc (cheap enough for every heartbeat)."""
    try:
        with open("/proc/self/statm", "rb") as f:
            return int(f.read().split()[1]) * _PAGE
    except OSError:
        return 0


class CommandError(Exception):
    """A request the runtime refuses (unknown command, no scene yet); answered as an error."""

    status = 400

    def __init__(self, message: str, code: str, status: int = 400) -> None:
        super().__init__(message)
        self.code = code
        self.status = status


def error_body(exc: BaseException) -> dict[str, Any]:
    """The ``error`` member of a failed reply. Domain errors keep their HTTP status and code."""
    body: dict[str, Any] = {
        "type": type(exc).__name__,
        "message": str(exc),
        "traceback": "".join(traceback.format_exception(exc)),
    }
    if isinstance(exc, DeepbuilderError):
        body.update(status=exc.status, code=exc.code, message=exc.detail)
    elif isinstance(exc, CommandError):
        body.update(status=exc.status, code=exc.code)
    elif isinstance(exc, ValidationError):
        body.update(status=422, code="validation_error")
    return body


class WorkerRuntime:
    """Serve requests from ``channel`` until end of file."""

    def __init__(self, channel: BlockingChannel) -> None:
        self.channel = channel
        self.scene: Scene | None = None
        self.busy = False
        self._hb_stop = threading.Event()
        self._hb_thread: threading.Thread | None = None

    # ------------------------------------------------------------------ heartbeat
    def start_heartbeat(self, interval_s: float) -> None:
        if self._hb_thread is not None:
            return

        def beat() -> None:
            seq = 0
            while not self._hb_stop.wait(interval_s):
                seq += 1
                try:
                    self.channel.send({"hb": seq, "rss": rss_bytes(), "busy": self.busy})
                except OSError:
                    return

        self._hb_thread = threading.Thread(target=beat, name="heartbeat", daemon=True)
        self._hb_thread.start()

    # ------------------------------------------------------------------ commands
    def _init(self, args: dict[str, Any]) -> dict[str, Any]:
        if self.scene is not None:
            raise CommandError("expected _init once, got it again", "already_initialised", 409)
        self.start_heartbeat(float(args.get("heartbeat_interval_s", 0.5)))
        cls = load_scene_class(str(args["scene"]))
        config = cls.Config.model_validate(args.get("config") or {})
        session_dir = Path(str(args.get("session_dir") or "."))
        session_dir.mkdir(parents=True, exist_ok=True)
        self.scene = cls(config, session_dir)
        return {"pid": os.getpid(), "scene": cls.name, "rss": rss_bytes()}

    def dispatch(self, cmd: str, args: dict[str, Any]) -> tuple[Any, str | None]:
        """Run one request; return ``(result, health)``."""
        if cmd == "_ping":
            return {"pong": True, "pid": os.getpid()}, None
        if cmd == "_init":
            return self._init(args), None
        scene = self.scene
        if scene is None:
            raise CommandError(f"expected _init before {cmd!r}", "not_initialised", 409)
        spec = scene.commands.get(cmd)
        if spec is None:
            raise CommandError(f"expected a command in {sorted(scene.commands)}, got {cmd!r}", "unknown_command", 404)
        model = spec[1].model_validate(args)
        try:
            result = scene.handle(cmd, model)
        finally:
            health = self._health(scene)
        return result, health

    def _after_reply(self) -> None:
        """The scene's :meth:`~simulation.worker.scenes.base.Scene.after_reply`, once the reply is on its way: work
        for the next command done while the reply travels and the client thinks (issue 34). A failure there is
        logged, not answered (the reply is sent); the next command meets the same state as without it."""
        if self.scene is None:
            return
        try:
            self.scene.after_reply()
        except Exception:
            logger.exception("after_reply failed")

    @staticmethod
    def _health(scene: Scene) -> str | None:
        try:
            return scene.check_health()
        except Exception as exc:
            return f"check_health raised {type(exc).__name__}: {exc}"

    # ------------------------------------------------------------------ loop
    def serve(self) -> None:
        try:
            while True:
                try:
                    req = self.channel.recv()
                except (ProtocolError, ValueError) as exc:
                    logger.error("bad frame from the manager, ending: %s", exc)
                    return
                if req is None:
                    return
                rid = req.get("id") if isinstance(req, dict) else None
                if not isinstance(req, dict) or not isinstance(req.get("cmd"), str):
                    self._send({"id": rid, "ok": False, "health": None,
                                "error": {"type": "ProtocolError", "message": "expected {id, cmd, args}",
                                          "traceback": "", "status": 400, "code": "bad_request"}})
                    continue
                if req["cmd"] == "_exit":
                    self._send({"id": rid, "ok": True, "result": None, "health": None})
                    return
                self.busy = True
                health: str | None = None
                try:
                    args = req.get("args") or {}
                    if not isinstance(args, dict):
                        raise CommandError(f"expected args as an object, got {type(args).__name__}", "bad_args", 422)
                    result, health = self.dispatch(req["cmd"], args)
                    reply = {"id": rid, "ok": True, "result": result, "health": health}
                except Exception as exc:
                    if self.scene is not None and health is None:
                        health = self._health(self.scene)
                    reply = {"id": rid, "ok": False, "error": error_body(exc), "health": health}
                finally:
                    self.busy = False
                self._send(reply)
                self._after_reply()
        finally:
            self._hb_stop.set()
            if self.scene is not None:
                try:
                    self.scene.close()
                except Exception:
                    logger.exception("scene close failed")

    def _send(self, reply: dict[str, Any]) -> None:
        try:
            self.channel.send(reply)
        except (TypeError, ProtocolError) as exc:  # result not serialisable or too large
            self.channel.send({"id": reply.get("id"), "ok": False, "health": reply.get("health"),
                               "error": error_body(exc)})
