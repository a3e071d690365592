"""The registry of scenes a worker can host.

Entries are ``"module:Class"`` strings imported on first use, so that listing scenes
stays cheap. Extra scenes (the test-only ones under ``tests/``) are added through the
manager's settings, never by editing this table. The manager reads each scene's light spec instead of
its class (:data:`simulation.worker.scenes.spec.BUILTIN_SPECS`, the same names), so it imports no engine.
"""

from __future__ import annotations

import importlib
from functools import cache

from services.errors import NotFound
from simulation.worker.scenes.base import Scene

BUILTIN_SCENES: dict[str, str] = {
    "block_drop": "simulation.worker.scenes.block_drop:BlockDropScene",
    "block_stacking": "simulation.worker.scenes.block_stacking:BlockStackingScene",
    "printing": "simulation.worker.scenes.printing:PrintingScene",
}


@cache
def load_scene_class(target: str) -> type[Scene]:
    """Import ``"module:Class"`` and check that it is a :class:`Scene`."""
    module_name, _, class_name = target.partition(":")
    cls = getattr(importlib.import_module(module_name), class_name)
    if not (isinstance(cls, type) and issubclass(cls, Scene)):
        raise TypeError(f"expected {target} to name a Scene subclass, got {cls!r}")
    return cls


def resolve(name: str, registry: dict[str, str]) -> type[Scene]:
    try:
        return load_scene_class(registry[name])
    except KeyError:
        raise NotFound(f"expected a scene in {sorted(registry)}, got {name!r}", code="unknown_scene") from None
