"""Signed distance fields of a state (negative inside, metres), for the state encoder of case study B.

Three paths, measured in ``bench/geometry_sdf.py`` (30-segment state, 64^3 grid, 2-core CPU):

- :func:`mesh_sdf_grid` (the default, any closed mesh): exact point-triangle distances in a band of
  ``SDF_BAND_VOXELS`` voxels around every triangle, then the closest triangle is propagated by fast sweeping
  (8 octant orders, each voxel scoring its 3 causal neighbours' triangles exactly, as Bridson's makelevelset3);
  the sign comes from ray parity along z through the voxel columns. The loops run in C (:mod:`native`, built
  on first use): about 50 ms and 0.23 mm max error on a 30-segment state (2,600 triangles). Chosen because it
  is general (client meshes, printed segments with missing corners are not boxes) and met both targets.
  Without a C compiler the same steps run in numpy (band pairs, then ``distance_transform_edt`` to carry
  closest points): 150+ ms and up to 5 mm error far from the surface.
- :func:`boxes_sdf_grid` (analytic union of oriented boxes): the minimum of box SDFs. Exact outside, right
  sign inside, but the depth is underestimated where boxes overlap, and printed segments are not boxes (missing
  corners), so it only serves states made of blocks (``PrintState.exact_boxes``) and as a bound.
- :func:`exact_signed_distance` (reference): every point against every triangle. Exact and slow (seconds for
  64^3); the tests and the bench use it to check the others.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
from scipy import ndimage

from geometry_service.errors import GeometryInputError
from geometry_service.lib import native as _native
from geometry_service.lib.tolerances import (
    SDF_BAND_VOXELS,
    SDF_MAX_ABS_BOUND,
    SDF_MAX_POINTS,
    SDF_REFINE_VOXELS,
    SDF_SWEEP_ROUNDS,
)

logger = logging.getLogger(__name__)

#: sub-voxel offset of the parity rays, so that no ray meets a mesh edge or vertex exactly
_RAY_JITTER = (1.2345678e-6, 2.3456789e-6)


class Grid:
    """A regular grid: ``bounds : (2, 3)`` (min, max corners) sampled at ``shape`` points per axis, corners
    included. ``axes[i] : (shape[i],)``; points are ordered x-major (index ``[i, j, k]``)."""

    def __init__(self, bounds: Sequence[Sequence[float]] | np.ndarray, shape: Sequence[int]) -> None:
        b = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
        s = tuple(int(n) for n in shape)
        if len(s) != 3 or min(s) < 2:
            raise GeometryInputError(f"expected a grid shape of 3 sizes >= 2, got {list(shape)}")
        if int(np.prod(s)) > SDF_MAX_POINTS:
            raise GeometryInputError(f"expected a grid of at most {SDF_MAX_POINTS} points, got {int(np.prod(s))}")
        if not np.all(np.isfinite(b)) or np.any(b[1] <= b[0]):
            raise GeometryInputError(f"expected finite bounds with min < max on every axis, got {b.tolist()}")
        if np.abs(b).max() > SDF_MAX_ABS_BOUND:
            raise GeometryInputError(f"expected bounds within +-{SDF_MAX_ABS_BOUND:g} m, got {b.tolist()}")
        self.bounds, self.shape = b, s
        self.axes = [np.linspace(b[0, i], b[1, i], s[i]) for i in range(3)]
        self.spacing = (b[1] - b[0]) / (np.asarray(s) - 1)

    def points(self) -> np.ndarray:
        """All grid points, (prod(shape), 3)."""
        x, y, z = np.meshgrid(*self.axes, indexing="ij")
        return np.column_stack([x.ravel(), y.ravel(), z.ravel()])


def closest_points_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest point on triangle (a, b, c) to p, pairwise. All (k, 3); returns (k, 3). (Ericson, RTCD 5.1.5.)"""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    vc, vb, va = d1 * d4 - d3 * d2, d5 * d2 - d1 * d6, d3 * d6 - d5 * d4
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        out = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]
        # edge and vertex regions, lowest priority first so that the higher ones overwrite
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        out = np.where(m[:, None], b + (c - b) * t[:, None], out)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        out = np.where(m[:, None], a + ac * (d2 / (d2 - d6))[:, None], out)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out = np.where(m[:, None], a + ab * (d1 / (d1 - d3))[:, None], out)
    out = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, out)
    out = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, out)
    out = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, out)
    return out


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[:, 0] * v[:, 0] + u[:, 1] * v[:, 1] + u[:, 2] * v[:, 2]


def _parity_inside(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Inside test of ``points : (n, 3)`` against closed ``tri : (m, 3, 3)``: odd crossings of a ray to -z."""
    x = points[:, 0] + _RAY_JITTER[0]
    y = points[:, 1] + _RAY_JITTER[1]
    inside = np.zeros(len(points), dtype=bool)
    for t in tri:
        (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = t
        det = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
        if abs(det) < 1e-300:
            continue
        l0 = ((y1 - y2) * (x - x2) + (x2 - x1) * (y - y2)) / det
        l1 = ((y2 - y0) * (x - x2) + (x0 - x2) * (y - y2)) / det
        l2 = 1.0 - l0 - l1
        hit = (l0 > 0) & (l1 > 0) & (l2 > 0)
        zc = l0 * z0 + l1 * z1 + l2 * z2
        inside ^= hit & (zc < points[:, 2])
    return inside


def exact_signed_distance(points: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                          chunk: int = 4096) -> np.ndarray:
    """Reference SDF at ``points : (n, 3)`` of a closed mesh: every point against every triangle. Slow."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p = points[s:s + chunk]
        best = np.full(len(p), np.inf)
        for t in tri:
            k = len(p)
            cp = closest_points_on_triangles(p, np.broadcast_to(t[0], (k, 3)), np.broadcast_to(t[1], (k, 3)),
                                             np.broadcast_to(t[2], (k, 3)))
            np.minimum(best, np.sum((p - cp) ** 2, axis=1), out=best)
        d = np.sqrt(best)
        out[s:s + chunk] = np.where(_parity_inside(p, tri), -d, d)
    return out


def mesh_sdf_grid(vertices: np.ndarray, faces: np.ndarray, grid: Grid, band_voxels: float = SDF_BAND_VOXELS,
                  refine_voxels: float = SDF_REFINE_VOXELS, native: bool = True) -> np.ndarray:
    """SDF of a closed mesh on ``grid``: exact in a band, closest-point transform beyond. Returns ``shape``."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    h = grid.spacing
    band = float(band_voxels * h.max())
    origin = grid.bounds[0]
    if native:
        out = _native.signed_grid(tri, origin, h, grid.shape, band, _RAY_JITTER, SDF_SWEEP_ROUNDS)
        if out is not None:
            if np.isinf(out).any():  # no voxel in the band: nothing to propagate from
                raise GeometryInputError(_far_message(band))
            return out
    shape = np.asarray(grid.shape)
    lo = np.clip(np.ceil((tri.min(axis=1) - band - origin) / h), 0, shape - 1).astype(np.int64)
    hi = np.clip(np.floor((tri.max(axis=1) + band - origin) / h), -1, shape - 1).astype(np.int64)
    ext = np.maximum(hi - lo + 1, 0)
    counts = ext.prod(axis=1)
    tri_idx = np.repeat(np.arange(len(tri)), counts)
    local = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    e = ext[tri_idx]
    ii = lo[tri_idx, 0] + local // (e[:, 1] * e[:, 2])
    jj = lo[tri_idx, 1] + (local // e[:, 2]) % e[:, 1]
    kk = lo[tri_idx, 2] + local % e[:, 2]
    p = np.column_stack([origin[0] + ii * h[0], origin[1] + jj * h[1], origin[2] + kk * h[2]])
    # drop pairs farther than the band from the triangle's plane before the costly closest-point test
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    near = np.abs(_dot(p - tri[tri_idx, 0], normal[tri_idx])) <= band
    p, tri_idx = p[near], tri_idx[near]
    flat = ((ii[near] * shape[1] + jj[near]) * shape[2] + kk[near])
    t = tri[tri_idx]
    cp = closest_points_on_triangles(p, t[:, 0], t[:, 1], t[:, 2])
    d2 = np.sum((p - cp) ** 2, axis=1)
    n = int(shape.prod())
    best = np.full(n, np.inf)
    np.minimum.at(best, flat, d2)
    winner = d2 <= best[flat]
    nearest_tri = np.zeros(n, dtype=np.int64)
    nearest_tri[flat[winner]] = tri_idx[winner]
    closest = np.zeros((n, 3))
    closest[flat[winner]] = cp[winner]
    in_band = best <= band * band
    if not in_band.any():
        raise GeometryInputError(_far_message(band))
    if not in_band.all():
        _, idx = ndimage.distance_transform_edt(~in_band.reshape(grid.shape), sampling=h, return_indices=True)
        src = np.ravel_multi_index(tuple(idx), grid.shape).ravel()
        pts = grid.points()
        far = np.flatnonzero(~in_band)
        best[far] = np.sum((pts[far] - closest[src[far]]) ** 2, axis=1)
        # near the band the closest point of the nearest band voxel may be off by up to a voxel; there, take the
        # exact distance to its triangle instead (far away the error of the point shrinks as h^2 / distance)
        close = far[best[far] <= (refine_voxels * h.max()) ** 2]
        pf, tf = pts[close], tri[nearest_tri[src[close]]]
        best[close] = np.sum((pf - closest_points_on_triangles(pf, tf[:, 0], tf[:, 1], tf[:, 2])) ** 2, axis=1)
    dist = np.sqrt(best).reshape(grid.shape)
    return np.where(_grid_inside(tri, grid), -dist, dist)


def _far_message(band: float) -> str:
    return (f"expected the mesh to come within {band:.3g} m (1.5 voxels) of a grid point, got it farther away: "
            "choose bounds around the state")


def _column_crossings(tri: np.ndarray, grid: Grid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the vertical lines through the grid's voxel columns (offset by ``_RAY_JITTER``, so that none meets an
    edge or a vertex exactly) cross ``tri : (m, 3, 3)``: column indices ``i, j : (k,)`` and the crossings' z
    ``(k,)``, one per line and triangle crossed."""
    h, origin, shape = grid.spacing, grid.bounds[0], grid.shape
    xy = tri[:, :, :2]
    lo = np.clip(np.ceil((xy.min(axis=1) - origin[:2]) / h[:2]), 0, np.asarray(shape[:2]) - 1).astype(np.int64)
    hi = np.clip(np.floor((xy.max(axis=1) - origin[:2]) / h[:2]), -1, np.asarray(shape[:2]) - 1).astype(np.int64)
    ext = np.maximum(hi - lo + 1, 0)
    counts = ext.prod(axis=1)
    ti = np.repeat(np.arange(len(tri)), counts)
    local = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
    ii = lo[ti, 0] + local // ext[ti, 1]
    jj = lo[ti, 1] + local % ext[ti, 1]
    x = origin[0] + ii * h[0] + _RAY_JITTER[0]
    y = origin[1] + jj * h[1] + _RAY_JITTER[1]
    t = tri[ti]
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = (t[:, q].T for q in range(3))
    det = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
    ok = np.abs(det) > 1e-300
    det = np.where(ok, det, 1.0)
    l0 = ((y1 - y2) * (x - x2) + (x2 - x1) * (y - y2)) / det
    l1 = ((y2 - y0) * (x - x2) + (x0 - x2) * (y - y2)) / det
    l2 = 1.0 - l0 - l1
    hit = ok & (l0 > 0) & (l1 > 0) & (l2 > 0)
    return ii[hit], jj[hit], (l0 * z0 + l1 * z1 + l2 * z2)[hit]


def _grid_inside(tri: np.ndarray, grid: Grid) -> np.ndarray:
    """Inside mask (shape) by parity along +z through every voxel column (half-open crossings)."""
    origin, h, shape = grid.bounds[0], grid.spacing, grid.shape
    ii, jj, zc = _column_crossings(tri, grid)
    k0 = np.clip(np.floor((zc - origin[2]) / h[2]).astype(np.int64) + 1, 0, shape[2])
    crossings = np.zeros((shape[0], shape[1], shape[2] + 1), dtype=np.int32)
    np.add.at(crossings, (ii, jj, k0), 1)
    return (np.cumsum(crossings, axis=2)[:, :, : shape[2]] % 2).astype(bool)


def column_tops(vertices: np.ndarray, faces: np.ndarray, grid: Grid, native: bool = True) -> np.ndarray:
    """The highest point of a closed mesh (``vertices : (n, 3)``, ``faces : (m, 3)``) over each voxel column of
    ``grid``: ``(shape[0], shape[1])`` float, the z (m) where the vertical line through the column leaves the solid
    for the last time, NaN where the line misses it. Exact (a ray cast per column), where reading the top off the
    SDF finds it to a fraction of a voxel. The loop runs in C (``native``), else in numpy."""
    if not len(faces):
        return np.full(grid.shape[:2], np.nan)
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    tops = _native.column_tops(tri, grid.bounds[0], grid.spacing, grid.shape, _RAY_JITTER) if native else None
    if tops is None:  # no C compiler: the same lines in numpy
        tops = np.full(grid.shape[:2], -np.inf)
        ii, jj, zc = _column_crossings(tri, grid)
        np.maximum.at(tops, (ii, jj), zc)
    return np.where(np.isinf(tops), np.nan, tops)


def boxes_sdf_grid(sizes: np.ndarray, frames: np.ndarray, grid: Grid) -> np.ndarray:
    """Minimum of the SDFs of oriented boxes ``sizes : (k, 3)``, ``frames : (k, 4, 4)`` (box to world)."""
    x, y, z = (a.astype(np.float32) for a in np.meshgrid(*grid.axes, indexing="ij", sparse=True))
    out = np.full(grid.shape, np.inf, dtype=np.float32)
    for size, frame in zip(sizes, frames, strict=True):
        r, o = frame[:3, :3].astype(np.float32), frame[:3, 3].astype(np.float32)
        half = 0.5 * np.asarray(size, dtype=np.float32)
        q = [np.abs(r[0, i] * (x - o[0]) + r[1, i] * (y - o[1]) + r[2, i] * (z - o[2])) - half[i] for i in range(3)]
        outside = np.sqrt(sum(np.maximum(qi, 0) ** 2 for qi in q))
        inside = np.minimum(np.maximum(np.maximum(q[0], q[1]), q[2]), 0)
        np.minimum(out, outside + inside, out=out)
    return out.astype(np.float64)
