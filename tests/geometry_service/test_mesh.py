"""Bad meshes are refused with a message that says what was wrong."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from geometry_service.errors import InvalidMesh
from geometry_service.lib.mesh import box, from_manifold, to_manifold
from geometry_service.lib.tolerances import MeshLimits


@pytest.fixture
def cube() -> tuple[np.ndarray, np.ndarray]:
    return from_manifold(box((1.0, 1.0, 1.0)))


def test_valid_cube_round_trips(cube: tuple[np.ndarray, np.ndarray]) -> None:
    solid = to_manifold(*cube)
    assert solid.volume() == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda v, f: (v[:0], f[:0]), "non-empty"),
        (lambda v, f: (np.where(np.arange(len(v))[:, None] == 2, np.nan, v), f), "finite"),
        (lambda v, f: (v, f[:-1]), "watertight"),
        (lambda v, f: (v * 1e200, f), "within"),
        (lambda v, f: (v, np.vstack([f, f[:2]])), "manifold"),
        (lambda v, f: (v, f[:, ::-1]), "outward"),
        (lambda v, f: (v, np.where(f == 0, len(v) + 5, f)), "indices"),
        (lambda v, f: (np.vstack([v, v[:1]]), np.vstack([f, [[0, 0, 1]]])), "degenerate"),
    ],
    ids=["empty", "nan", "open", "huge", "non_manifold", "inverted", "bad_index", "degenerate"],
)
def test_bad_mesh_refused(cube: tuple[np.ndarray, np.ndarray], mutate: Any, message: str) -> None:
    v, f = mutate(*cube)
    with pytest.raises(InvalidMesh, match=message):
        to_manifold(v, f)


def test_zero_area_triangle_refused(cube: tuple[np.ndarray, np.ndarray]) -> None:
    v, f = cube
    v = np.vstack([v, (v[0] + v[1]) / 2])  # a collinear vertex makes a sliver of zero area
    f = np.vstack([f, [[0, 1, len(v) - 1]]])
    with pytest.raises(InvalidMesh, match="degenerate"):
        to_manifold(v, f)


def test_over_large_mesh_refused(cube: tuple[np.ndarray, np.ndarray]) -> None:
    with pytest.raises(InvalidMesh, match="at most 100 vertices and 11 faces, got 8 vertices and 12 faces"):
        to_manifold(*cube, limits=MeshLimits(max_vertices=100, max_faces=11))
