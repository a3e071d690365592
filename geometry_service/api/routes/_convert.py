"""Conversions between the JSON schemas and the library, shared by the routes."""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import manifold3d as m3d
import numpy as np

from geometry_service.config import Settings
from geometry_service.errors import GeometryInputError
from geometry_service.lib.mesh import from_manifold, to_manifold
from services.errors import DeepbuilderError
from services.schemas import Mesh


class SolidCache:
    """The last few checked solids by content hash. An RL client sends the same state with every candidate until
    a segment is printed; a hit skips the checks, the manifold3d build (2.4 ms for 2,600 triangles) and the
    collider the first boolean builds (4 ms). Solids are immutable, so sharing them between requests is safe."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[bytes, m3d.Manifold] = OrderedDict()
        self._lock = threading.Lock()

    def get_or_build(self, v: np.ndarray, f: np.ndarray, build: Callable[[], m3d.Manifold]) -> m3d.Manifold:
        if self.size <= 0:
            return build()
        key = hashlib.blake2b(v.tobytes() + b"|" + f.tobytes(), digest_size=16).digest()
        with self._lock:
            hit = self._items.get(key)
            if hit is not None:
                self._items.move_to_end(key)
                return hit
        solid = build()
        with self._lock:
            self._items[key] = solid
            while len(self._items) > self.size:
                self._items.popitem(last=False)
        return solid


def state_solid(mesh: Mesh, settings: Settings, cache: SolidCache | None = None,
                what: str = "state mesh") -> m3d.Manifold:
    """The checked solid of a request's mesh (:class:`InvalidMesh` -> 422 when it is not a valid closed solid)."""
    v, f = _arrays(mesh, settings, what)
    if cache is None:
        return to_manifold(v, f, settings.limits(), what)
    return cache.get_or_build(v, f, lambda: to_manifold(v, f, settings.limits(), what))


def _arrays(mesh: Mesh, settings: Settings, what: str) -> tuple[Any, Any]:
    limits = settings.limits()
    if len(mesh.vertices) > limits.max_vertices or len(mesh.faces) > limits.max_faces:
        raise GeometryInputError(
            f"expected a {what} of at most {limits.max_vertices} vertices and {limits.max_faces} faces, "
            f"got {len(mesh.vertices)} vertices and {len(mesh.faces)} faces", code="invalid_mesh")
    return mesh.arrays()


def mesh_arrays(mesh: Mesh, settings: Settings, cache: SolidCache | None = None,
                what: str = "state mesh") -> tuple[Any, Any]:
    """Checked arrays of a mesh (the same checks as :func:`state_solid`)."""
    solid = state_solid(mesh, settings, cache, what)
    return from_manifold(solid)


def mesh_json(solid: m3d.Manifold) -> dict[str, Any]:
    v, f = from_manifold(solid)
    return {"vertices": v, "faces": f}


@contextmanager
def guarded() -> Iterator[None]:
    """Turn a numerical failure on valid-looking input into a 422 with what went wrong (never a 500)."""
    try:
        yield
    except DeepbuilderError:
        raise
    except (ValueError, ArithmeticError, RuntimeError, IndexError) as exc:
        raise GeometryInputError(f"expected geometry the library can process, got a failure: "
                                 f"{type(exc).__name__}: {exc}") from exc
