"""The incremental SDF (issue 34) against the full computation on grown and deformed states: unions of boxes as the
printing scene grows them (boxes on boxes, so the union cuts faces into new triangles), one box moved a little and
one moved a lot, a return to an earlier state."""

from __future__ import annotations

from collections.abc import Iterator

import manifold3d as m3d
import numpy as np

from geometry_service.lib import Grid, from_manifold, mesh_sdf_grid
from geometry_service.lib.mesh import box
from geometry_service.lib.sdf import exact_signed_distance
from geometry_service.lib.sdf_incremental import IncrementalSDF, triangle_keys

#: the printing scene's play volume grid
GRID = Grid([[-1.0, -0.25, -0.02], [-0.5, 0.25, 0.5]], (64, 64, 64))


def _frame(x: float, y: float, z: float, yaw: float = 0.0, tilt: float = 0.0) -> np.ndarray:
    c, s, ct, st = np.cos(yaw), np.sin(yaw), np.cos(tilt), np.sin(tilt)
    f = np.eye(4)
    f[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.array(
        [[1.0, 0.0, 0.0], [0.0, ct, -st], [0.0, st, ct]])
    f[:3, 3] = [x, y, z]
    return f


#: a block and segments on it and on each other, turned and tilted (sizes m, frames)
PARTS = [((0.09, 0.09, 0.09), _frame(-0.78, 0.02, 0.045, 0.3)),
         ((0.09, 0.06, 0.03), _frame(-0.76, 0.03, 0.10, 0.5, 0.1)),
         ((0.05, 0.09, 0.03), _frame(-0.72, -0.02, 0.13, -0.2)),
         ((0.09, 0.03, 0.04), _frame(-0.80, 0.05, 0.16, 1.0, -0.2)),
         ((0.04, 0.04, 0.12), _frame(-0.66, -0.05, 0.06)),
         ((0.09, 0.05, 0.02), _frame(-0.70, -0.03, 0.13, 0.1, 0.15))]


def _mesh(parts: list[tuple[tuple[float, float, float], np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    solid = m3d.Manifold.batch_boolean([box(s, f) for s, f in parts], m3d.OpType.Add)
    return from_manifold(solid)


def deformed() -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
    """``PARTS`` deformed: the last segment sags 0.2 mm, then another one moves 1 cm too: (the move, the mesh)."""
    parts = list(PARTS)
    for i, dx in ((5, 2e-4), (3, 0.01)):
        size, frame = parts[i]
        moved = frame.copy()
        moved[:3, 3] += [dx, 0.0, -dx]
        parts[i] = (size, moved)
        yield (dx, *_mesh(parts))


def _check(inc: IncrementalSDF, got: np.ndarray, v: np.ndarray, f: np.ndarray) -> None:
    want = mesh_sdf_grid(v, f, GRID).astype(np.float32)
    diff = np.abs(got.astype(np.float64) - want)
    band = np.abs(want) <= inc.band
    assert diff[band].max() <= 1e-6  # the band: the same distances to the same triangles, to rounding
    assert np.array_equal(np.signbit(got), np.signbit(want))  # the sign: the same parity
    differ = np.flatnonzero(diff.ravel() > 1e-6)
    assert len(differ) <= 0.01 * diff.size  # beyond the band, a few voxels where the propagation found another...
    worst = differ[np.argsort(-diff.ravel()[differ])][:150]
    if len(worst):  # ...triangle: at worst as far from the exact distance as the full computation's sweeps
        exact = np.abs(exact_signed_distance(GRID.points()[worst], v, f))
        err_inc = np.abs(np.abs(got.ravel()[worst]) - exact)
        err_full = np.abs(np.abs(want.ravel()[worst]) - exact)
        assert err_inc.max() <= err_full.max() + 1e-6
        assert np.all(err_inc <= err_full + 1e-4)  # and never 0.1 mm worse at a voxel (the sweeps err 0.23 mm)


def test_growing_then_deforming_matches_the_full_sdf() -> None:
    inc = IncrementalSDF(GRID, max_share=0.6, max_reset=1.0)  # these small states change a large share at a time
    v, f = _mesh(PARTS[:1])
    assert np.array_equal(inc.full(v, f), mesh_sdf_grid(v, f, GRID).astype(np.float32))  # exactly the full one
    cut = 0.0
    for k in range(2, len(PARTS) + 1):  # grown: a box cuts the faces it stands on, or stands apart
        v, f = _mesh(PARTS[:k])
        got = inc.update(v, f)
        assert inc.stats["path"] == "incremental", inc.stats
        assert inc.stats["dropped"] < len(f) / 2 and inc.stats["added"] > 0
        cut += float(inc.stats["dropped"])
        _check(inc, got, v, f)
    assert cut > 0
    for _, v, f in deformed():
        got = inc.update(v, f)
        assert inc.stats["path"] == "incremental", inc.stats
        _check(inc, got, v, f)


def test_unchanged_back_to_an_earlier_state_and_everything_changed() -> None:
    inc = IncrementalSDF(GRID, max_share=0.9, max_reset=1.0)  # updated even where most of it changed
    v1, f1 = _mesh(PARTS[:2])
    first = inc.full(v1, f1)
    v2, f2 = _mesh(PARTS[:4])
    inc.update(v2, f2)
    again = inc.update(v2, f2)
    assert inc.stats["path"] == "unchanged"
    back = inc.update(v1, f1)  # a restored snapshot: the segments' triangles go, the block's come back
    assert inc.stats["path"] == "incremental"
    _check(inc, back, v1, f1)
    assert np.abs(back - first).max() <= 1e-6
    elsewhere = [((0.09, 0.09, 0.09), _frame(-0.6, -0.1, 0.045))]
    v3, f3 = _mesh(elsewhere)
    out = inc.update(v3, f3)  # nothing in common: computed whole
    assert inc.stats["path"] == "full" and inc.stats["reason"] == "share"
    assert np.array_equal(out, mesh_sdf_grid(v3, f3, GRID).astype(np.float32))
    assert again.shape == GRID.shape and again.dtype == np.float32
    cautious = IncrementalSDF(GRID, max_share=0.9)  # by default computed whole once most voxels lost their triangle
    cautious.full(v2, f2)
    assert np.array_equal(cautious.update(v1, f1), mesh_sdf_grid(v1, f1, GRID).astype(np.float32))
    assert cautious.stats["path"] == "full" and cautious.stats["reason"] == "reset"


def test_triangle_keys_match_turned_triangles_only() -> None:
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    keys = triangle_keys(v, np.array([[0, 1, 2], [1, 2, 0], [2, 0, 1], [0, 2, 1]]))
    assert keys[0] == keys[1] == keys[2] and keys[3] != keys[0]  # turned: the same; flipped: another
