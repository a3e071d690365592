"""How the env reaches a ``block_stacking`` scene: over HTTP through the instance manager, or in-process.

Both backends have the same small interface (:class:`Backend`): ``open()`` makes sure an instance
exists, ``call(command, args)`` runs one scene command and returns its content, ``images(dest)``
saves the session's screenshots, ``close()`` ends the instance. Faults are translated into the
agent's errors: :class:`~agent.errors.InstanceRestarted` (the world behind the episode is gone),
:class:`~agent.errors.WorkerFault` (no answer; retry after a reset) and
:class:`~agent.errors.InvalidAction` (a ``ValueError``: the caller sent bad input).
"""

from __future__ import annotations

import atexit
import logging
import tempfile
import weakref
from pathlib import Path
from typing import Any, Protocol

import httpx
import orjson
from pydantic import ValidationError

from agent.envs import scene_api
from agent.errors import InstanceRestarted, InvalidAction, NoCapacity, WorkerFault
from services.errors import InvalidInput
from services.schemas import session_files
from simulation.worker.scenes import load_scene_class
from simulation.worker.scenes.base import Scene

logger = logging.getLogger(__name__)


class Backend(Protocol):
    def open(self) -> None: ...

    def call(self, command: str, args: dict[str, Any]) -> Any: ...

    def images(self, dest: Path) -> Path | None: ...

    def close(self) -> None: ...


def _detail(resp: httpx.Response) -> tuple[str, dict[str, Any]]:
    try:
        body = resp.json()
    except ValueError:
        return resp.text[:500], {}
    if isinstance(body, dict):
        return str(body.get("detail", body)), body
    return str(body), {}


#: a call's body is orjson's bytes
_JSON = {"Content-Type": "application/json"}
#: the header that carries an instance's lease (the manager gives it to whoever created the instance)
LEASE_HEADER = "X-Deepbuilder-Lease"
_OPEN: weakref.WeakSet[HttpBackend] = weakref.WeakSet()


@atexit.register
def _release_all() -> None:
    """At interpreter exit, end the instances of backends that were never closed (a script that forgot)."""
    for backend in list(_OPEN):
        backend.close()


class HttpBackend:
    """A session's instance on the instance manager (``POST /instances``, ``POST /instances/{id}/call``).

    One ``httpx.Client`` with keep-alive per backend; a call names the instance's generation so that
    a restart behind our back shows up as 409 instead of a silently fresh world. The instance belongs to
    this backend: the lease from ``POST /instances`` goes with every call, and ``close()`` (or the end of
    the interpreter) ends the instance with it, so that no slot stays taken.
    """

    def __init__(
        self,
        manager_url: str = "http://127.0.0.1:8000",
        session: str = "agent",
        scene: str = scene_api.SCENE,
        config: dict[str, Any] | None = None,
        token: str | None = None,
        timeout_s: float = 60.0,
        delete_on_close: bool = True,
    ) -> None:
        self.session = session
        self.scene = scene
        self.config = dict(config or {})
        self.timeout_s = timeout_s
        self.delete_on_close = delete_on_close
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self._client = httpx.Client(
            base_url=manager_url.rstrip("/"),
            headers=headers,
            timeout=httpx.Timeout(timeout_s + 10.0, connect=10.0),
            limits=httpx.Limits(max_keepalive_connections=2, keepalive_expiry=120.0),
        )
        self.instance_id: str | None = None
        self.generation: int | None = None
        self.lease: str | None = None
        _OPEN.add(self)

    def open(self) -> None:
        """Start (or, for a live session, re-use) this session's instance; learn its current generation."""
        body = {"session": self.session, "scene": self.scene, "config": self.config}
        try:
            resp = self._client.post("/instances", json=body)
        except httpx.HTTPError as exc:
            raise WorkerFault(f"expected the manager to answer POST /instances, got {exc!r}") from exc
        if resp.status_code in (400, 404, 422):
            detail, _ = _detail(resp)
            raise InvalidAction(f"the manager refused the instance ({resp.status_code}): {detail}")
        if resp.status_code == 403:
            detail, _ = _detail(resp)
            raise InvalidAction(f"session {self.session!r} is held by another client: {detail} (choose another "
                                "session name, or free it)")
        if resp.status_code == 503:
            detail, _ = _detail(resp)
            raise NoCapacity(f"the manager has no free instance slot: {detail}")
        if resp.status_code not in (200, 201):
            detail, _ = _detail(resp)
            raise WorkerFault(f"expected 200/201 from POST /instances, got {resp.status_code}: {detail}")
        inst = resp.json()
        self.instance_id = str(inst["id"])
        self.generation = int(inst["generation"])
        lease = inst.get("lease")
        if lease:
            self.lease = str(lease)
            self._client.headers[LEASE_HEADER] = self.lease
        logger.debug("session %s: instance %s generation %s", self.session, self.instance_id, self.generation)

    def call(self, command: str, args: dict[str, Any]) -> Any:
        if self.instance_id is None:
            self.open()
        body = {"command": command, "args": args, "generation": self.generation, "timeout_s": self.timeout_s}
        try:
            # orjson both ways (the manager's own codec, numpy values too): the same values, a printed act's reply
            # decoded in a sixth of the stdlib's time (issue 34)
            resp = self._client.post(f"/instances/{self.instance_id}/call",
                                     content=orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY), headers=_JSON)
        except httpx.HTTPError as exc:
            raise WorkerFault(f"expected an answer to {command!r}, got {exc!r}") from exc
        if resp.status_code == 200:
            reply = orjson.loads(resp.content)
            return reply["content"]
        detail, payload = _detail(resp)
        if resp.status_code == 409:
            gen = payload.get("generation")
            self.generation = int(gen) if gen is not None else None
            raise InstanceRestarted(f"instance {self.instance_id} was restarted: {detail}", generation=self.generation)
        if resp.status_code == 404:
            self.instance_id = None  # gone (killed); the next open() starts a fresh one
            raise InstanceRestarted(f"instance gone: {detail}")
        if resp.status_code in (400, 422):
            raise InvalidAction(f"{command!r} refused: {detail}")
        if resp.status_code == 504 or payload.get("error") == "worker_failed":
            # the worker died or overran its timeout: the manager replaces it, the episode's world is gone
            gen = payload.get("generation")
            raise InstanceRestarted(f"the worker was lost during {command!r}: {detail}", generation=gen)
        raise WorkerFault(f"expected 200 from {command!r}, got {resp.status_code}: {detail}")

    def images(self, dest: Path) -> Path | None:
        """Save the zip of this session's screenshots and exports to ``dest``; ``None`` when there is no instance."""
        if self.instance_id is None:
            return None
        resp = self._client.get(f"/instances/{self.instance_id}/images")
        if resp.status_code != 200:
            detail, _ = _detail(resp)
            raise WorkerFault(f"expected a zip from the images route, got {resp.status_code}: {detail}")
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(resp.content)
        return dest

    def close(self) -> None:
        """End this session's instance (with its lease) and the connection; a second close does nothing."""
        _OPEN.discard(self)
        if self._client.is_closed:
            return
        if self.delete_on_close and self.instance_id is not None:
            try:
                resp = self._client.delete(f"/instances/{self.instance_id}")
                if resp.status_code not in (200, 202, 204, 404):
                    detail, _ = _detail(resp)
                    logger.warning("could not end instance %s (%s): %s", self.instance_id, resp.status_code, detail)
            except httpx.HTTPError as exc:
                logger.warning("could not end instance %s: %r", self.instance_id, exc)
        self.instance_id = None
        self._client.close()


class LocalBackend:
    """The same scene code in this process (no manager, no HTTP); for speed and for debugging.

    It mirrors the manager's semantics: a scene that reports itself faulty (``check_health``) or
    raises is rebuilt and the caller gets :class:`InstanceRestarted` / :class:`WorkerFault`.
    """

    def __init__(
        self,
        config: dict[str, Any] | None = None,
        session_dir: str | Path | None = None,
        scene_target: str = scene_api.SCENE_TARGET,
    ) -> None:
        self.config = dict(config or {})
        self._cls = load_scene_class(scene_target)
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if session_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="deepbuilder-local-")
            session_dir = self._tmp.name
        self.session_dir = Path(session_dir)
        self.session_dir.mkdir(parents=True, exist_ok=True)
        self.scene: Scene | None = None
        self.generation = 0

    def open(self) -> None:
        if self.scene is not None:
            return
        try:
            cfg = self._cls.Config.model_validate(self.config)
        except ValidationError as exc:
            raise InvalidAction(f"the scene refused its config: {exc}") from exc
        self.scene = self._cls(cfg, self.session_dir)

    def _rebuild(self) -> None:
        if self.scene is not None:
            try:
                self.scene.close()
            except Exception:  # a broken scene may fail to close; it is being replaced anyway
                logger.exception("closing a faulty scene failed")
        self.scene = None
        self.generation += 1
        self.open()

    def call(self, command: str, args: dict[str, Any]) -> Any:
        self.open()
        assert self.scene is not None
        try:
            _, model, _ = self._cls.commands[command]
        except KeyError:
            raise InvalidAction(f"expected a command in {sorted(self._cls.commands)}, got {command!r}") from None
        try:
            parsed = model.model_validate(args)
        except ValidationError as exc:
            raise InvalidAction(f"{command!r} refused its args: {exc}") from exc
        try:
            result = self.scene.handle(command, parsed)
        except (ValueError, InvalidInput) as exc:  # the scene's own "bad input": the caller's fault
            raise InvalidAction(f"{command!r} refused: {exc}") from exc
        except Exception as exc:
            logger.exception("scene %s failed in %r; rebuilding it", self._cls.name, command)
            self._rebuild()
            raise WorkerFault(f"{command!r} failed in the scene: {exc!r}") from exc
        reason = self.scene.check_health()
        if reason is not None:
            logger.warning("scene %s reports a fault (%s); rebuilding it", self._cls.name, reason)
            self._rebuild()
            raise InstanceRestarted(f"the scene was reset: {reason}", generation=self.generation)
        return result

    def images(self, dest: Path) -> Path | None:
        """Zip this session's screenshots and exports (as the manager's images route does) to ``dest``."""
        import zipfile

        files = session_files(self.session_dir)
        if not files:
            return None
        dest.parent.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(dest, "w", compression=zipfile.ZIP_STORED) as zf:
            for f in files:
                zf.write(f, arcname=f.name)
        return dest

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
