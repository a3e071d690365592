"""SDF sign and values against an analytic box SDF and against the exact reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geometry_service.errors import GeometryInputError
from geometry_service.lib import native
from geometry_service.lib.candidate import quat_to_matrix
from geometry_service.lib.mesh import box, from_manifold
from geometry_service.lib.scenarios import grow_state
from geometry_service.lib.sdf import Grid, boxes_sdf_grid, column_tops, exact_signed_distance, mesh_sdf_grid

TOL = 2e-3  # the error bound for the SDF


def analytic_box_sdf(points: np.ndarray, size: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Textbook SDF of an oriented box, written independently of the library."""
    local = (points - frame[:3, 3]) @ frame[:3, :3]
    q = np.abs(local) - size / 2
    return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)


@pytest.fixture
def tilted_box() -> tuple[np.ndarray, np.ndarray]:
    frame = np.eye(4)
    frame[:3, :3] = quat_to_matrix([0.2, -0.3, 0.4, 0.85])
    frame[:3, 3] = [0.01, -0.02, 0.03]
    return np.array([0.12, 0.07, 0.2]), frame


@pytest.mark.parametrize("use_native", [True, False], ids=["native", "numpy"])
def test_mesh_sdf_matches_analytic_box(tilted_box: tuple[np.ndarray, np.ndarray], use_native: bool) -> None:
    if use_native and native.load() is None:
        pytest.skip("no C compiler here: the native kernel cannot be built")
    size, frame = tilted_box
    v, f = from_manifold(box(size, frame))
    grid = Grid([[-0.2, -0.2, -0.2], [0.2, 0.2, 0.2]], (24, 24, 24))
    got = mesh_sdf_grid(v, f, grid, native=use_native).ravel()
    want = analytic_box_sdf(grid.points(), size, frame)
    assert np.array_equal(got < 0, want < 0)  # sign everywhere
    assert np.abs(got - want).max() < (1e-4 if use_native else 5 * TOL)
    assert (want < 0).sum() > 100  # the grid does see the inside


def test_a_degenerate_triangle_changes_no_distance(tilted_box: tuple[np.ndarray, np.ndarray]) -> None:
    """A zero-area triangle on the box's edge (two corners and their midpoint) adds no surface: the kernel's
    triangle record (no normal for it) must not read it as a plane through the grid."""
    if native.load() is None:
        pytest.skip("no C compiler here: the native kernel cannot be built")
    size, frame = tilted_box
    v, f = from_manifold(box(size, frame))
    a, b = f[0][0], f[0][1]
    v2 = np.vstack([v, (v[a] + v[b]) / 2])
    f2 = np.vstack([f, [[a, b, len(v)]]])
    grid = Grid([[-0.2, -0.2, -0.2], [0.2, 0.2, 0.2]], (24, 24, 24))
    assert np.abs(mesh_sdf_grid(v2, f2, grid) - mesh_sdf_grid(v, f, grid)).max() < 1e-12


@pytest.mark.parametrize("use_native", [True, False], ids=["native", "numpy"])
def test_column_tops_are_the_top_faces_of_a_tilted_box(tilted_box: tuple[np.ndarray, np.ndarray],
                                                       use_native: bool) -> None:
    if use_native and native.load() is None:
        pytest.skip("no C compiler here: the native kernel cannot be built")
    size, frame = tilted_box
    v, f = from_manifold(box(size, frame))
    grid = Grid([[-0.2, -0.2, -0.2], [0.2, 0.2, 0.2]], (40, 40, 8))
    tops = column_tops(v, f, grid, native=use_native)
    assert tops.shape == (40, 40)
    # the reference: on each column's line (x, y), the highest z inside the box, the analytic SDF sampled every 0.1 mm
    zs = np.linspace(-0.2, 0.2, 4001)
    for i in range(0, 40, 3):
        for j in range(0, 40, 3):
            x, y = grid.axes[0][i], grid.axes[1][j]
            d = analytic_box_sdf(np.column_stack([np.full_like(zs, x), np.full_like(zs, y), zs]), size, frame)
            inside = np.flatnonzero(d < 0)
            if len(inside) == 0:
                assert np.isnan(tops[i, j]) or analytic_box_sdf(np.array([[x, y, tops[i, j]]]), size, frame)[0] < 1e-6
                continue
            assert tops[i, j] == pytest.approx(zs[inside[-1]], abs=2e-4)  # the grid of zs: 0.1 mm
    assert np.isfinite(tops).sum() > 100 and np.isnan(tops).sum() > 100
    assert np.isnan(column_tops(v[:0], f[:0], grid)).all()  # nothing: every line misses


def test_boxes_sdf_is_the_analytic_box(tilted_box: tuple[np.ndarray, np.ndarray]) -> None:
    size, frame = tilted_box
    grid = Grid([[-0.2, -0.2, -0.2], [0.2, 0.2, 0.2]], (16, 16, 16))
    got = boxes_sdf_grid(size[None], frame[None], grid).ravel()
    assert np.abs(got - analytic_box_sdf(grid.points(), size, frame)).max() < 1e-6


def test_exact_reference_matches_analytic_box(tilted_box: tuple[np.ndarray, np.ndarray]) -> None:
    size, frame = tilted_box
    v, f = from_manifold(box(size, frame))
    pts = np.random.default_rng(0).uniform(-0.2, 0.2, (500, 3))
    assert np.abs(exact_signed_distance(pts, v, f) - analytic_box_sdf(pts, size, frame)).max() < 1e-9


def test_grown_state_sdf_within_2_mm_of_exact() -> None:
    state = grow_state(np.random.default_rng(11), segments=10)
    v, f = state.mesh()
    lo, hi = np.asarray(state.solid.bounding_box()).reshape(2, 3)
    grid = Grid(np.stack([lo - 0.03, hi + 0.03]), (32, 32, 32))
    got = mesh_sdf_grid(v, f, grid).ravel()
    pick = np.random.default_rng(1).choice(got.size, 1500, replace=False)
    want = exact_signed_distance(grid.points()[pick], v, f)
    assert np.array_equal(got[pick] < 0, want < 0)
    assert np.abs(got[pick] - want).max() < TOL


def test_union_of_boxes_underestimates_depth_where_boxes_overlap() -> None:
    """Why the analytic box path is not the default: inside an overlap the minimum of box SDFs is too shallow."""
    sizes = np.array([[0.1, 0.1, 0.1], [0.1, 0.1, 0.1]])
    frames = np.repeat(np.eye(4)[None], 2, axis=0)
    frames[1, 2, 3] = 0.08  # second box 80 mm above the first: 20 mm overlap
    grid = Grid([[-0.1013, -0.1017, -0.1011], [0.1013, 0.1017, 0.2011]], (21, 21, 31))  # no point on a face
    approx = boxes_sdf_grid(sizes, frames, grid)
    union = box(sizes[0], frames[0]) + box(sizes[1], frames[1])
    exact = mesh_sdf_grid(*from_manifold(union), grid)
    outside = exact > 0
    assert np.abs(approx[outside] - exact[outside]).max() < 1e-6  # exact outside
    assert np.array_equal(approx < 0, exact < 0)  # right sign
    assert (approx - exact).max() > 0.01  # but centimetres too shallow inside the overlap


@pytest.mark.parametrize("use_native", [True, False], ids=["native", "numpy"])
def test_mesh_far_from_grid_is_refused(use_native: bool) -> None:
    v, f = from_manifold(box((0.1, 0.1, 0.1)))
    with pytest.raises(GeometryInputError, match="bounds around the state"):
        mesh_sdf_grid(v, f, Grid([[5, 5, 5], [6, 6, 6]], (8, 8, 8)), native=use_native)


def test_grid_validation() -> None:
    with pytest.raises(GeometryInputError, match="min < max"):
        Grid([[0, 0, 0], [0, 1, 1]], (8, 8, 8))
    with pytest.raises(GeometryInputError, match="at most"):
        Grid([[0, 0, 0], [1, 1, 1]], (1024, 1024, 8))
    with pytest.raises(GeometryInputError, match="shape"):
        Grid([[0, 0, 0], [1, 1, 1]], (1, 8, 8))
    assert math.isclose(Grid([[0, 0, 0], [1, 2, 3]], (3, 5, 4)).spacing[1], 0.5)
