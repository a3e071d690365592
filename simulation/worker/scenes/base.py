"""What a scene is: a pybullet world with named commands, hosted by one worker process.

A scene declares its ``Config`` (a pydantic model, validated when the instance starts)
and its commands, each a method decorated with :func:`command` that takes one
pydantic args model and returns JSON-able data (dicts, lists, numbers, numpy arrays).
The manager reads the same declarations to answer ``GET /scenes`` and to validate a
call's args before it reaches the worker.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from pydantic import BaseModel, ConfigDict

F = TypeVar("F", bound=Callable[..., Any])


class NoArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SceneConfig(BaseModel):
    """Base of every scene's config: unknown keys are refused."""

    model_config = ConfigDict(extra="forbid")


def command(args: type[BaseModel] = NoArgs, *, name: str | None = None, doc: str | None = None) -> Callable[[F], F]:
    """Mark a scene method as a command taking ``args`` (a pydantic model)."""

    def mark(fn: F) -> F:
        fn.__scene_command__ = (name or fn.__name__, args, doc or (fn.__doc__ or "").strip())  # type: ignore[attr-defined]
        return fn

    return mark


class Scene:
    """Base class of scenes. Subclasses set ``name``, ``description``, ``Config`` and decorate commands."""

    name: ClassVar[str]
    description: ClassVar[str] = ""
    Config: ClassVar[type[SceneConfig]] = SceneConfig
    #: filled by ``__init_subclass__``: command name -> (method name, args model, doc)
    commands: ClassVar[dict[str, tuple[str, type[BaseModel], str]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        found: dict[str, tuple[str, type[BaseModel], str]] = {}
        for klass in reversed(cls.__mro__):
            for attr, value in vars(klass).items():
                spec = getattr(value, "__scene_command__", None)
                if spec is not None:
                    found[spec[0]] = (attr, spec[1], spec[2])
        cls.commands = found

    def __init__(self, config: SceneConfig, session_dir: Path) -> None:
        self.config = config
        #: where this session's files (screenshots) go; the manager's images route zips it.
        self.session_dir = session_dir

    def handle(self, command_name: str, args: BaseModel) -> Any:
        method_name, _, _ = self.commands[command_name]
        return getattr(self, method_name)(args)

    @command(NoArgs)
    def ping(self, args: NoArgs) -> dict[str, Any]:
        """A no-op round trip (every scene has it)."""
        return {"pong": True}

    def check_health(self) -> str | None:
        """Return a reason when the simulation is faulty (NaN, bodies flying off), else ``None``.

        Called by the worker after every command; a reason makes the manager reset the instance."""
        return None

    def close(self) -> None:
        """Release the physics client and other resources."""

    @classmethod
    def describe(cls) -> dict[str, Any]:
        """The scene as ``GET /scenes`` shows it."""
        return {
            "name": cls.name,
            "description": cls.description,
            "config_schema": cls.Config.model_json_schema(),
            "commands": {
                cmd: {"doc": doc, "args_schema": model.model_json_schema()}
                for cmd, (_, model, doc) in sorted(cls.commands.items())
            },
        }
