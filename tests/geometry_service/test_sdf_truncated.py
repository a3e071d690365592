"""The truncated SDF (issue 34: an encoder that reads the SDF clamped to +-t): computed whole and updated where the mesh
changed, against the whole SDF clamped and the exact distance, on grown, deformed and restored states (the states of
``test_sdf_incremental``); the kernel's trimmed band against its whole voxel boxes, slivers, and the reset voxels'
triangles found in C against numpy."""

from __future__ import annotations

import numpy as np

from geometry_service.lib import mesh_sdf_grid, native
from geometry_service.lib.sdf import exact_signed_distance
from geometry_service.lib.sdf_incremental import IncrementalSDF, _touching
from geometry_service.lib.tolerances import SDF_SLIVER_TOL
from tests.geometry_service.test_sdf_incremental import GRID, PARTS, _frame, _mesh, deformed

#: the shipped CAE-144's truncation: 3 voxels of the play volume grid's largest spacing
T = 3 * float(GRID.spacing.max())


def _check(got: np.ndarray, v: np.ndarray, f: np.ndarray, exact: bool = True) -> int:
    """``got`` is the SDF of the mesh clamped to +-T: the same sign as the whole SDF everywhere, +-T wherever the whole
    SDF's clamp is, and within the clamp the exact distance, which is the whole SDF's value wherever that holds the
    nearest triangle. Returns the voxels where it differs from the whole SDF clamped (where the whole SDF's
    propagation found a farther triangle)."""
    ft = np.float32(T)
    want = np.clip(mesh_sdf_grid(v, f, GRID).astype(np.float32), -ft, ft)
    assert got.dtype == np.float32 and got.shape == GRID.shape
    assert np.array_equal(np.signbit(got), np.signbit(want))  # the same parity
    assert np.abs(got).max() <= ft
    g, w = got.ravel(), want.ravel()
    near = (np.abs(g) < ft) | (np.abs(w) < ft)
    assert np.array_equal(g[~near], w[~near])  # both clamped: exactly +-T
    differ = np.flatnonzero(g != w)
    assert len(differ) <= 0.01 * g.size
    if exact:  # within the clamp, the exact distance (to float32 rounding)
        idx = np.flatnonzero(near)
        e = np.clip(exact_signed_distance(GRID.points()[idx], v, f), -T, T)
        assert np.abs(g[idx] - e).max() <= 1e-8
        held = np.abs(w[idx] - e) <= 1e-8  # where the whole SDF's value is the exact one, the same value
        assert np.abs(g[idx] - w[idx])[held].max() <= 1e-8
        assert np.count_nonzero(~held) == np.count_nonzero(np.abs(g[idx] - w[idx]) > 1e-8)
    return len(differ)


def test_growing_deforming_and_restoring_match_the_whole_sdf_clamped() -> None:
    inc = IncrementalSDF(GRID, max_share=0.9, max_reset=1.0, truncation=T)  # updated even where most changed
    v, f = _mesh(PARTS[:1])
    first = inc.full(v, f)
    _check(first, v, f)
    differ = 0
    for k in range(2, len(PARTS) + 1):  # grown: a box cuts the faces it stands on, or stands apart
        v, f = _mesh(PARTS[:k])
        got = inc.update(v, f)
        assert inc.stats["path"] == "incremental" and inc.stats["processed"] == 0, inc.stats  # nothing propagated
        assert np.array_equal(got, IncrementalSDF(GRID, truncation=T).full(v, f))  # as if computed whole
        differ += _check(got, v, f, exact=k == len(PARTS))
        if k == 3:
            earlier = got
    assert differ > 0  # the whole SDF's sweeps found a farther triangle within the clamp somewhere
    for dx, v, f in deformed():  # the last segment sags 0.2 mm, then another one moves 1 cm
        got = inc.update(v, f)
        assert inc.stats["path"] == "incremental" and inc.stats["reset_voxels"] > 0, inc.stats
        assert np.array_equal(got, IncrementalSDF(GRID, truncation=T).full(v, f))
        _check(got, v, f, exact=dx > 1e-3)
    v1, f1 = _mesh(PARTS[:3])
    back = inc.update(v1, f1)  # a restored snapshot: the later segments' triangles go, the faces they cut come back
    assert inc.stats["path"] == "incremental"
    assert np.array_equal(back, earlier)
    assert np.array_equal(inc.update(v1, f1), earlier) and inc.stats["path"] == "unchanged"
    v3, f3 = _mesh([((0.09, 0.09, 0.09), _frame(-0.6, -0.1, 0.045))])
    out = inc.update(v3, f3)  # nothing in common: computed whole
    assert inc.stats["path"] == "full" and inc.stats["reason"] == "share"
    _check(out, v3, f3, exact=False)


def test_the_trimmed_band_visits_what_the_whole_boxes_would_score() -> None:
    parts = [(s, f) for s, f in PARTS] + [((0.05, 0.05, 0.05), _frame(-0.9, 0.15, 0.1, 0.7, 0.6)),
                                           ((0.03, 0.08, 0.02), _frame(-0.6, 0.1, 0.3, -1.1, 1.2))]
    v, f = _mesh(parts)  # faces turned and tilted every way
    trimmed, whole = IncrementalSDF(GRID, truncation=T), IncrementalSDF(GRID, truncation=T)
    whole.trim = False
    assert np.array_equal(trimmed.full(v, f), whole.full(v, f))
    assert np.array_equal(trimmed.d2, whole.d2) and np.array_equal(trimmed.best, whole.best)


def test_a_sliver_is_as_far_as_its_edges() -> None:
    lib = native.load()
    assert lib is not None
    # a triangle 8 cm long and 1e-17 m high: its normal is rounding, Ericson's regions misplace the points near it
    tri = np.array([[[-0.75, 0.0, 0.1], [-0.75, 0.0, 0.18], [-0.75 + 1e-17, 1e-17, 0.1812]]])
    rec = native.triangle_records(tri, SDF_SLIVER_TOL)
    assert np.all(rec.reshape(-1, native.TREC)[:, 9:12] == 0)  # taken as degenerate
    assert np.any(native.triangle_records(tri).reshape(-1, native.TREC)[:, 9:12] != 0)  # by default not
    n = int(np.prod(GRID.shape))
    d2, best = np.full(n, T * T), np.full(n, -1, dtype=np.int64)
    o, h, s = GRID.bounds[0].copy(), GRID.spacing.copy(), np.asarray(GRID.shape, dtype=np.int64)
    lib.sdf_tband(tri.reshape(-1), rec, np.zeros(1, dtype=np.int64), 1, o, h, s, T, 0, 1, d2, best,
                  np.zeros(n, dtype=np.uint8))
    idx = np.flatnonzero(best == 0)
    assert len(idx) > 100
    exact = np.abs(exact_signed_distance(GRID.points()[idx], tri.reshape(3, 3), np.array([[0, 1, 2]])))
    assert np.abs(np.sqrt(d2[idx]) - exact).max() <= 1e-12


def test_the_reset_voxels_triangles_found_in_c_are_numpys() -> None:
    v, f = _mesh(PARTS)
    tri = v[f]
    inc = IncrementalSDF(GRID, truncation=T)
    rng = np.random.default_rng(0)
    for share in (0.0, 1e-4, 0.01):
        mark = (rng.random(int(np.prod(GRID.shape))) < share).astype(np.uint8)
        mark |= 2 * (rng.random(mark.size) < 0.5).astype(np.uint8)  # other marks are no reset
        want = _touching(tri, (mark & 1).astype(bool).reshape(GRID.shape), GRID, inc.band)
        assert np.array_equal(inc._touching(tri, mark), want)
        assert len(want) > 0 or share == 0.0


def test_the_truncation_must_be_a_length() -> None:
    import pytest

    from geometry_service.errors import GeometryInputError

    for bad in (0.0, -0.01, float("inf"), float("nan")):
        with pytest.raises(GeometryInputError, match="truncation"):
            IncrementalSDF(GRID, truncation=bad)
