"""Checked conversion between arrays and manifold3d solids.

``vertices : (n, 3) float`` in metres and ``faces : (m, 3) int`` (counter-clockwise seen from outside).
Every mesh that enters the library passes :func:`check_mesh` first, so the functions below it can assume a
finite, non-degenerate, closed, oriented 2-manifold.
"""

from __future__ import annotations

import logging

import manifold3d as m3d
import numpy as np

from geometry_service.errors import InvalidMesh
from geometry_service.lib.tolerances import DEGENERATE_AREA, MeshLimits

logger = logging.getLogger(__name__)


def check_mesh(vertices: np.ndarray, faces: np.ndarray, limits: MeshLimits | None = None, what: str = "mesh") -> None:
    """Raise :class:`InvalidMesh` with what was wrong, or return when the mesh is a valid closed solid.

    vertices : (n, 3) float; faces : (m, 3) int.
    """
    limits = limits or MeshLimits()
    v = np.asarray(vertices)
    f = np.asarray(faces)
    if v.size == 0 or f.size == 0:
        raise InvalidMesh(f"expected a non-empty {what}, got {len(v)} vertices and {len(f)} faces")
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise InvalidMesh(f"expected {what} vertices (n, 3) and faces (m, 3), got {v.shape} and {f.shape}")
    if len(v) > limits.max_vertices or len(f) > limits.max_faces:
        raise InvalidMesh(
            f"expected a {what} of at most {limits.max_vertices} vertices and {limits.max_faces} faces, "
            f"got {len(v)} vertices and {len(f)} faces"
        )
    if not np.all(np.isfinite(v)):
        bad = int(np.argwhere(~np.isfinite(v).all(axis=1))[0, 0])
        raise InvalidMesh(f"expected finite {what} vertices, got {v[bad].tolist()} at vertex {bad}")
    if np.abs(v).max() > limits.max_abs_coordinate:
        raise InvalidMesh(f"expected {what} coordinates within +-{limits.max_abs_coordinate:g} m, got "
                          f"{float(np.abs(v).max()):.3g}")
    if not np.issubdtype(f.dtype, np.integer):
        raise InvalidMesh(f"expected integer {what} face indices, got dtype {f.dtype}")
    if f.min() < 0 or f.max() >= len(v):
        raise InvalidMesh(f"expected {what} face indices in [0, {len(v) - 1}], got range [{f.min()}, {f.max()}]")
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    degenerate = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2]) | (area < DEGENERATE_AREA)
    if degenerate.any():
        i = int(np.argmax(degenerate))
        raise InvalidMesh(
            f"expected non-degenerate triangles in the {what} (area >= {DEGENERATE_AREA} m^2), "
            f"got {int(degenerate.sum())}, e.g. face {i} {f[i].tolist()} with area {area[i]:.3g}"
        )
    _check_edges(f, what)
    volume = float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
    if volume <= 0:
        raise InvalidMesh(f"expected a {what} with outward-facing triangles (positive volume), got volume {volume:.3g}")


def _check_edges(f: np.ndarray, what: str) -> None:
    n = int(f.max()) + 1
    a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]]).astype(np.int64)
    b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]]).astype(np.int64)
    _, counts = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_counts=True)
    if (counts == 1).any():
        raise InvalidMesh(f"expected a watertight {what} (every edge shared by 2 faces), got "
                          f"{int((counts == 1).sum())} boundary edges used by 1 face")
    if (counts > 2).any():
        raise InvalidMesh(f"expected a manifold {what} (every edge shared by exactly 2 faces), got "
                          f"{int((counts > 2).sum())} edges shared by more")
    directed = np.sort(a * n + b)
    twice = int((directed[1:] == directed[:-1]).sum())
    if twice:
        raise InvalidMesh(f"expected consistently oriented faces in the {what}, got {twice} edges "
                          "traversed twice in the same direction")


def to_manifold(vertices: np.ndarray, faces: np.ndarray, limits: MeshLimits | None = None,
                what: str = "mesh") -> m3d.Manifold:
    """Check the mesh and return it as a manifold3d solid (double precision)."""
    v = np.array(vertices, dtype=np.float64, order="C")  # a writeable copy: nanobind refuses read-only views
    f = np.array(faces, order="C")
    check_mesh(v, f, limits, what)
    solid = m3d.Manifold(m3d.Mesh64(vert_properties=v, tri_verts=f.astype(np.uint64)))
    status = solid.status()
    if status != m3d.Error.NoError:
        raise InvalidMesh(f"expected a closed 2-manifold {what}, got manifold3d status {status.name}")
    if solid.is_empty():
        raise InvalidMesh(f"expected a {what} with volume, got an empty solid after merging vertices")
    return solid


def from_manifold(solid: m3d.Manifold) -> tuple[np.ndarray, np.ndarray]:
    """Return ``vertices : (n, 3) float64`` and ``faces : (m, 3) int64`` of a solid."""
    mesh = solid.to_mesh64()
    v = np.array(np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3], order="C")
    f = np.array(np.asarray(mesh.tri_verts, dtype=np.int64).reshape(-1, 3), order="C")
    return v, f


def box(size: tuple[float, float, float] | np.ndarray, transform: np.ndarray | None = None) -> m3d.Manifold:
    """A cuboid of ``size : (3,)`` centred at the origin, then moved by ``transform : (4, 4)`` if given."""
    solid = m3d.Manifold.cube(tuple(float(s) for s in size), True)
    if transform is not None:
        solid = solid.transform(np.asarray(transform, dtype=np.float64)[:3, :4])
    return solid


def boxes_union(sizes: np.ndarray, transforms: np.ndarray) -> m3d.Manifold:
    """Union of oriented boxes. sizes : (k, 3); transforms : (k, 4, 4)."""
    parts = [box(s, t) for s, t in zip(sizes, transforms, strict=True)]
    return m3d.Manifold.batch_boolean(parts, m3d.OpType.Add)


def tops_under(vertices: np.ndarray, faces: np.ndarray, xy: np.ndarray, floor: float = 0.0) -> np.ndarray:
    """Return ``z : (n,) float64``, the highest point of the mesh's surface straight above each of ``xy : (n, 2)``
    (m), or ``floor`` where nothing of it lies above (or where that is higher): a vertical ray cast from above
    against ``vertices : (v, 3)`` / ``faces : (f, 3)``, exact and independent of anything else in a physics world
    (a ray test there depends on which bodies stand in the way). Faces whose footprint has no area (walls) are
    skipped; a point on a shared edge counts for both faces (the same z). Only the faces whose footprint's box
    meets the points' box are tested: O(n * faces near the points)."""
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.full(len(pts), float(floor))
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not len(pts) or not len(f):
        return out
    tri = v[f]  # (m, 3, 3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    near = np.all(tri[:, :, :2].max(axis=1) >= lo, axis=1) & np.all(tri[:, :, :2].min(axis=1) <= hi, axis=1)
    tri = tri[near]
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    e1, e2 = b[:, :2] - a[:, :2], c[:, :2] - a[:, :2]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]  # twice the footprint's signed area
    flat = np.abs(det) > DEGENERATE_AREA
    a, b, c, e1, e2, det = a[flat], b[flat], c[flat], e1[flat], e2[flat], det[flat]
    if not len(det):
        return out
    d = pts[:, None, :] - a[None, :, :2]  # (n, m, 2)
    u = (d[..., 0] * e2[:, 1] - d[..., 1] * e2[:, 0]) / det
    w = (e1[:, 0] * d[..., 1] - e1[:, 1] * d[..., 0]) / det
    eps = 1e-12
    inside = (u >= -eps) & (w >= -eps) & (u + w <= 1.0 + eps)
    z = a[:, 2] + u * (b[:, 2] - a[:, 2]) + w * (c[:, 2] - a[:, 2])
    top = np.where(inside, z, -np.inf).max(axis=1)
    return np.maximum(out, top)
