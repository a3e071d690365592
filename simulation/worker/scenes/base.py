"""What a scene is: a pybullet world with named commands, hosted by one worker process.

A scene declares its ``Config`` (a pydantic model, validated when the instance starts)
and its commands, each a method decorated with :func:`command` that takes one
pydantic args model and returns JSON-able data (dicts, lists, numbers, numpy arrays).
A built-in scene declares these in a light spec module (``spec = SPEC``, see
:mod:`simulation.worker.scenes.spec`): the class takes its name, description and
``Config`` from it, its commands' docs too, and refuses to be defined when its
decorated commands or their models differ from the spec's. A class without a declared
spec gets one derived from its declarations. The manager reads only the specs to answer
``GET /scenes`` and to validate a call's args before it reaches the worker.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from pydantic import BaseModel

from simulation.worker.scenes.spec import PING, CommandSpec, NoArgs, SceneConfig, SceneSpec

__all__ = ["NoArgs", "Scene", "SceneConfig", "SceneSpec", "command"]

F = TypeVar("F", bound=Callable[..., Any])


def command(args: type[BaseModel] = NoArgs, *, name: str | None = None, doc: str | None = None) -> Callable[[F], F]:
    """Mark a scene method as a command taking ``args`` (a pydantic model)."""

    def mark(fn: F) -> F:
        fn.__scene_command__ = (name or fn.__name__, args, doc or (fn.__doc__ or "").strip())  # type: ignore[attr-defined]
        return fn

    return mark


class Scene:
    """Base class of scenes. Subclasses set ``spec`` (or ``name``, ``description``, ``Config``) and decorate
    commands."""

    name: ClassVar[str]
    description: ClassVar[str] = ""
    Config: ClassVar[type[SceneConfig]] = SceneConfig
    #: filled by ``__init_subclass__``: command name -> (method name, args model, doc)
    commands: ClassVar[dict[str, tuple[str, type[BaseModel], str]]] = {}
    #: declared by built-in scenes (their ``*_spec`` module), derived for the others by ``__init_subclass__``
    spec: ClassVar[SceneSpec]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        found: dict[str, tuple[str, type[BaseModel], str]] = {}
        for klass in reversed(cls.__mro__):
            for attr, value in vars(klass).items():
                mark = getattr(value, "__scene_command__", None)
                if mark is not None:
                    found[mark[0]] = (attr, mark[1], mark[2])
            declared = vars(klass).get("spec")
            if isinstance(declared, SceneSpec):  # its docs are the public ones
                found = {c: (attr, model, declared.commands[c].doc if c in declared.commands else doc)
                         for c, (attr, model, doc) in found.items()}
        cls.commands = found
        declared = vars(cls).get("spec")
        if isinstance(declared, SceneSpec):
            cls.name, cls.description, cls.Config = declared.name, declared.description, declared.config
            ours = {c: model for c, (_, model, _) in found.items()}
            theirs = {c: s.args for c, s in declared.commands.items()}
            if ours != theirs:
                raise TypeError(f"expected the commands of {cls.__qualname__} to be those of its spec "
                                f"{declared.name!r}: {sorted(theirs)} with their args models, got {sorted(ours)}")
        else:
            cls.spec = SceneSpec(
                name=getattr(cls, "name", cls.__name__), description=cls.description, config=cls.Config,
                commands={c: CommandSpec(model, doc) for c, (_, model, doc) in found.items()},
                scene=f"{cls.__module__}:{cls.__qualname__}")

    def __init__(self, config: SceneConfig, session_dir: Path) -> None:
        self.config = config
        #: where this session's files (screenshots) go; the manager's images route zips it.
        self.session_dir = session_dir

    def handle(self, command_name: str, args: BaseModel) -> Any:
        method_name, _, _ = self.commands[command_name]
        return getattr(self, method_name)(args)

    @command(PING.args, doc=PING.doc)
    def ping(self, args: NoArgs) -> dict[str, Any]:
        return {"pong": True}

    def after_reply(self) -> None:
        """Called by the worker after each reply is sent (and before the next command is read): work that the next
        command would otherwise do first, done off the round trip. It must not change what any command answers
        (in-process callers never call it). Default: nothing."""

    def check_health(self) -> str | None:
        """Return a reason when the simulation is faulty (NaN, bodies flying off), else ``None``.

        Called by the worker after every command; a reason makes the manager reset the instance."""
        return None

    def close(self) -> None:
        """Release the physics client and other resources."""

    @classmethod
    def describe(cls) -> dict[str, Any]:
        """The scene as ``GET /scenes`` shows it (its spec's description)."""
        return cls.spec.describe()
