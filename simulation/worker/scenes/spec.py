"""What the instance manager knows of a scene without hosting it: its name, config model and commands.

A :class:`SceneSpec` holds a scene's name, description, ``Config`` model and, per command, its args model and doc;
``describe()`` is what ``GET /scenes`` shows. Each built-in scene has a light ``<scene>_spec`` module (pydantic and
the kit only: no pybullet, no geometry stack) holding its spec, which the scene class declares as ``spec``
(:class:`simulation.worker.scenes.base.Scene` checks that its commands and models are exactly the spec's). The
manager loads only these specs (:data:`BUILTIN_SPECS`, :func:`load_spec`), so it validates a call's args without
importing an engine.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from typing import Any, NamedTuple

from pydantic import BaseModel, ConfigDict


class NoArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SceneConfig(BaseModel):
    """Base of every scene's config: unknown keys are refused."""

    model_config = ConfigDict(extra="forbid")


class CommandSpec(NamedTuple):
    args: type[BaseModel]
    doc: str


#: the command every scene has (``Scene.ping``)
PING = CommandSpec(NoArgs, "A no-op round trip (every scene has it).")

#: scene name -> ``"module:attribute"`` of its :class:`SceneSpec` (parallel to ``scenes.BUILTIN_SCENES``)
BUILTIN_SPECS: dict[str, str] = {
    "block_drop": "simulation.worker.scenes.block_drop_spec:SPEC",
    "block_stacking": "simulation.worker.scenes.block_stacking_spec:SPEC",
    "printing": "simulation.worker.scenes.printing_spec:SPEC",
}


@dataclass(frozen=True)
class SceneSpec:
    """A scene as the manager sees it. ``scene`` is the ``"module:Class"`` a worker hosts; ``commands`` gets
    ``ping`` added when it lacks it."""

    name: str
    description: str
    config: type[SceneConfig]
    commands: Mapping[str, CommandSpec]
    scene: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "commands", {"ping": PING, **self.commands})

    def describe(self) -> dict[str, Any]:
        """The scene as ``GET /scenes`` shows it."""
        return {
            "name": self.name,
            "description": self.description,
            "config_schema": self.config.model_json_schema(),
            "commands": {
                cmd: {"doc": c.doc, "args_schema": c.args.model_json_schema()}
                for cmd, c in sorted(self.commands.items())
            },
        }


@cache
def load_spec(target: str) -> SceneSpec:
    """The spec ``"module:attribute"`` names: a :class:`SceneSpec`, or a class carrying one as ``spec`` (every
    ``Scene`` subclass does; only light ones, such as the test scenes, should be named this way)."""
    module_name, _, attr = target.partition(":")
    obj = getattr(importlib.import_module(module_name), attr)
    spec = obj if isinstance(obj, SceneSpec) else getattr(obj, "spec", None)
    if not isinstance(spec, SceneSpec):
        raise TypeError(f"expected {target} to name a SceneSpec or a Scene class, got {obj!r}")
    return spec
