"""Bad meshes are refused with a message that says what was wrong."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from geometry_service.errors import InvalidMesh
from geometry_service.lib.mesh import box, from_manifold, to_manifold, tops_under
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


def test_tops_under_reads_the_highest_surface_straight_above() -> None:
    """Two stacked boxes and a leaning one: the top face where a point lies under a box, the floor where nothing
    does, the upper box where they stack, the leaning box's top face interpolated on the plane (hand values)."""
    def at(x: float, y: float, z: float, tilt: float = 0.0) -> np.ndarray:
        c, s = np.cos(tilt), np.sin(tilt)
        return np.array([[c, 0, s, x], [0, 1, 0, y], [-s, 0, c, z], [0, 0, 0, 1.0]])

    solid = box((0.1, 0.1, 0.1), at(0, 0, 0.05)) + box((0.1, 0.1, 0.1), at(0, 0, 0.15))
    v, f = from_manifold(solid)
    z = tops_under(v, f, np.array([[0.0, 0.0], [0.049, -0.049], [0.2, 0.0], [0.05, 0.0]]))
    np.testing.assert_allclose(z, [0.2, 0.2, 0.0, 0.2], atol=1e-12)
    tilt = np.radians(20.0)
    v2, f2 = from_manifold(box((0.2, 0.2, 0.02), at(1.0, 0.0, 0.5, tilt)))
    # the top face's plane through (1 + 0.01 sin t, 0, 0.5 + 0.01 cos t) with normal (sin t, 0, cos t)
    x = 1.03
    expected = 0.5 + 0.01 / np.cos(tilt) - (x - 1.0) * np.tan(tilt)
    np.testing.assert_allclose(tops_under(v2, f2, np.array([[x, 0.0]]), floor=-1.0), [expected], atol=1e-12)
    assert tops_under(v2, f2, np.zeros((0, 2))).shape == (0,)
    assert tops_under(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), np.array([[0.0, 0.0]]), floor=0.3)[0] == 0.3
