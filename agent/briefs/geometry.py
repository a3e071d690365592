"""What stands where, read off a state mesh by vertical rays: the geometry the brief checks need (issue 35).

:func:`columns` casts a vertical line through every point of an x-y grid over the play field and returns, per line,
where it enters and leaves the structure (a closed mesh: crossings pair up into solid intervals). From them:
``tops`` / ``bottoms`` (the highest and the lowest material over each point), a voxel occupancy (a voxel is solid
when its centre lies in an interval) and its connected parts (6-connected voxels, :func:`parts`).

Only numpy and scipy: the agent reads the scene's ``state_mesh`` reply (vertices, faces) and never imports the
geometry service. Lengths in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

#: the rays are shifted off the grid by this (m) so that none runs exactly along a mesh edge
RAY_JITTER = (1.37e-5, 2.91e-5)
#: rays per chunk of the vectorised triangle test
_CHUNK = 256


@dataclass(frozen=True)
class Columns:
    """Rays over an ``(nx, ny)`` grid: ``xs : (nx,)``, ``ys : (ny,)`` (m), ``res`` their spacing (m), and per ray
    the sorted z of its crossings (``crossings[i][j] : (2k,)``)."""

    xs: np.ndarray
    ys: np.ndarray
    res: float
    crossings: list[list[np.ndarray]]

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.xs), len(self.ys)

    def tops(self) -> np.ndarray:
        """``(nx, ny)``: the highest material z over each ray, 0 where there is none (the table)."""
        return np.array([[float(c[-1]) if len(c) else 0.0 for c in row] for row in self.crossings])

    def bottoms(self) -> np.ndarray:
        """``(nx, ny)``: the lowest material z over each ray, NaN where there is none."""
        return np.array([[float(c[0]) if len(c) else np.nan for c in row] for row in self.crossings])

    def occupancy(self, height: float) -> np.ndarray:
        """``(nx, ny, nz)`` bool voxels of edge ``res`` from the table to ``height``: solid where the voxel's centre
        lies inside the structure."""
        zc = (np.arange(max(1, round(height / self.res))) + 0.5) * self.res
        out = np.zeros((*self.shape, len(zc)), dtype=bool)
        for i, row in enumerate(self.crossings):
            for j, c in enumerate(row):
                if len(c):
                    out[i, j] = np.searchsorted(c, zc) % 2 == 1
        return out

    def index(self, x: float, y: float) -> tuple[int, int] | None:
        """The ray nearest ``(x, y)``, None outside the grid."""
        i, j = round((x - self.xs[0]) / self.res), round((y - self.ys[0]) / self.res)
        return (i, j) if 0 <= i < len(self.xs) and 0 <= j < len(self.ys) else None


def grid_axes(field_center: tuple[float, float], field_size: tuple[float, float], res: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Ray x and y (m) ``res`` apart over the field, half a spacing in from its edges."""
    (cx, cy), (sx, sy) = field_center, field_size
    nx, ny = max(1, round(sx / res)), max(1, round(sy / res))
    return (cx - sx / 2 + (np.arange(nx) + 0.5) * sx / nx, cy - sy / 2 + (np.arange(ny) + 0.5) * sy / ny)


def columns(vertices: np.ndarray, faces: np.ndarray, xs: np.ndarray, ys: np.ndarray, winding: bool = False
            ) -> Columns:
    """The crossings of the vertical rays over ``xs`` x ``ys`` with the closed mesh ``vertices : (n, 3)``,
    ``faces : (m, 3)``. ``winding``: keep only where a ray enters and leaves the union of the mesh's closed parts
    (its winding number turns non-zero and back to zero: faces facing down enter, up leave), so that parts that
    overlap or touch count once (a brief's target mesh); else every crossing (the state mesh, one union)."""
    nx, ny = len(xs), len(ys)
    res = float(xs[1] - xs[0]) if nx > 1 else float(ys[1] - ys[0]) if ny > 1 else 1.0
    out: list[list[np.ndarray]] = [[np.zeros(0) for _ in range(ny)] for _ in range(nx)]
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(faces):
        return Columns(np.asarray(xs), np.asarray(ys), res, out)
    tri = np.asarray(vertices, dtype=np.float64)[faces]  # (m, 3, 3)
    gx, gy = np.meshgrid(np.asarray(xs) + RAY_JITTER[0], np.asarray(ys) + RAY_JITTER[1], indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel()], axis=1)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    lo, hi = tri[:, :, :2].min(axis=1), tri[:, :, :2].max(axis=1)
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    keep = np.abs(det) > 1e-14  # vertical triangles: a ray never crosses them
    a, b, c, lo, hi, det = a[keep], b[keep], c[keep], lo[keep], hi[keep], det[keep]
    for start in range(0, len(pts), _CHUNK):
        p = pts[start:start + _CHUNK]
        near = ((p[:, None, 0] >= lo[None, :, 0]) & (p[:, None, 0] <= hi[None, :, 0])
                & (p[:, None, 1] >= lo[None, :, 1]) & (p[:, None, 1] <= hi[None, :, 1]))
        k, t = np.nonzero(near)
        if not len(k):
            continue
        px, py = p[k, 0], p[k, 1]
        ax, ay = a[t, 0], a[t, 1]
        u = ((px - ax) * (c[t, 1] - ay) - (c[t, 0] - ax) * (py - ay)) / det[t]
        v = ((b[t, 0] - ax) * (py - ay) - (px - ax) * (b[t, 1] - ay)) / det[t]
        hit = (u >= 0) & (v >= 0) & (u + v <= 1)
        z = a[t, 2] + u * (b[t, 2] - a[t, 2]) + v * (c[t, 2] - a[t, 2])
        k, z, up = k[hit] + start, z[hit], det[t][hit] > 0  # counter-clockwise from above: the face looks up
        if not len(k):
            continue
        order = np.lexsort((z, k))
        k, z, up = k[order], z[order], up[order]
        bounds = np.flatnonzero(np.diff(k)) + 1
        for kk, zz, uu in zip(np.split(k, bounds), np.split(z, bounds), np.split(up, bounds), strict=True):
            i, j = divmod(int(kk[0]), ny)
            out[i][j] = _union_crossings(zz, uu) if winding else zz
    return Columns(np.asarray(xs), np.asarray(ys), res, out)


def _union_crossings(z: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Of one ray's sorted crossings ``z`` (faces looking ``up`` or down), those where the winding number turns
    between zero and non-zero (outward normals; inward ones give the same union)."""
    inside = np.cumsum(np.where(up, -1, 1)) != 0
    change = inside != np.concatenate(([False], inside[:-1]))
    return z[change]


def parts(occupancy: np.ndarray) -> tuple[np.ndarray, int]:
    """The 6-connected parts of ``occupancy : (nx, ny, nz)`` bool: labels (0 empty, 1.. a part) and their count."""
    labels, count = ndimage.label(occupancy)
    return labels, int(count)
