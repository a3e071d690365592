"""The SDF of a state kept up to date after a change of its mesh (a printed segment, segments the deformation moved)
instead of recomputed whole (issue 34; ``bench/sdf_incremental.py``).

:class:`IncrementalSDF` keeps what the kernel of :func:`geometry_service.lib.sdf.mesh_sdf_grid` makes on the way to
the SDF: per voxel the squared distance to the closest triangle found and that triangle's index into a *table* of
triangles (with the kernel's records). An update is given the new mesh:

1. its triangles are matched with the table's by their vertices' coordinates (in a canonical turn of the three, so a
   triangle whose vertices the boolean turned matches): the table's unmatched ones are *dropped*, the mesh's
   unmatched ones *added*; the table becomes the kept ones and the added ones, i.e. the new mesh's triangles;
2. a voxel whose triangle was dropped takes the best of that triangle's replacements (the added triangles in its
   plane that overlap it: the union cuts faces it touches into new triangles) if one is as near as its distance was,
   i.e. the surface where its closest point lay is still there; otherwise it is reset;
3. the band (exact distances within ``band_voxels`` of a triangle) is scored for the added triangles over all their
   voxels, and for the kept triangles near the dropped ones over the reset voxels only (any other voxel already holds
   a value no worse than theirs: it was scored when they were added);
4. beyond the band, the closest triangles are propagated from the voxels that changed by a work list (a voxel that
   improved offers its triangle to its 6 neighbours; one that improves in turn is queued), where the full
   computation sweeps the whole grid in 8 orders;
5. the sign is the parity of the new mesh along +z through the voxel columns, as in the full computation.

Equal to the full computation where it is exact: within the band the same distances to the same triangles up to
rounding (a turned triangle's record rounds differently), the sign the same. Beyond the band both take the distance to
*a* triangle that propagation found; the work list's is the distance to the nearest one more often than the sweeps'
(a voxel's triangle is no worse than any of its 6 neighbours', where one round of sweeps offers each voxel 3 at a time),
so the two differ at a few hundred of the 262,144 voxels of a 64^3 grid, by less than the sweeps' own error (both are
distances to real triangles, so never below the exact one): see ``tests/geometry_service/test_sdf_incremental.py`` and
``bench/sdf_incremental.py``.

An update that drops more than ``max_share`` of the table, resets more than ``max_reset`` of the voxels, or leaves a
voxel unreached, computes the SDF whole
(``stats["path"] == "full"``). Values: float32 metres, negative inside, ``grid.shape``, as :func:`state_sdf` gives.

**Truncated** (``truncation`` t, m: for an encoder that reads the SDF clamped to +-t, such as the shipped CAE-144): the
band is t wide and is all there is. Every voxel starts at t^2 (no triangle nearer than t) and keeps the nearest
triangle nearer than t, which its band finds exactly (a triangle within t of a voxel has it in its band), so steps 1-3
and 5 as above and no propagation: the values are the exact distance clamped, ``clip(d, -t, t)``, everywhere, and so
those of the whole SDF clamped wherever that holds the nearest triangle; where its propagation (beyond 1.5 voxels)
found a farther one, it differs by that error (tests/geometry_service/test_sdf_truncated.py). The kernel visits, of
each triangle's box, only the voxels that may lie within t of it (the same values as the whole box, bit for bit), and
takes slivers (``SDF_SLIVER_TOL``) as their edges. The sign is the parity as always; the far field is never computed.

Both: the parity after an update is the last one flipped by the crossings of the dropped and the added triangles (a sum
mod 2 over triangles: the same as computed whole).
"""

from __future__ import annotations

import copy
import time
from typing import Any

import numpy as np

from geometry_service.errors import GeometryInputError
from geometry_service.lib import native as _native
from geometry_service.lib.sdf import _RAY_JITTER, Grid, mesh_sdf_grid
from geometry_service.lib.tolerances import (
    SDF_BAND_VOXELS,
    SDF_INCREMENTAL_MAX_RESET,
    SDF_INCREMENTAL_MAX_SHARE,
    SDF_SLIVER_TOL,
    SDF_SWEEP_ROUNDS,
)

#: two planes are the same when their unit normals' dot product and their offsets agree to this
_PLANE_TOL = 1e-9


def triangle_boxes(tri: np.ndarray) -> np.ndarray:
    """Axis-aligned bounds of ``tri : (m, 3, 3)`` -> ``(m, 2, 3)`` (min, max corners)."""
    return np.stack([tri.min(axis=1), tri.max(axis=1)], axis=1)


def meets(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(m, k)`` bool: bounds ``a : (m, 2, 3)`` overlap bounds ``b : (k, 2, 3)`` (touching counts)."""
    return np.all((a[:, None, 0] <= b[None, :, 1]) & (a[:, None, 1] >= b[None, :, 0]), axis=2)


def triangle_keys(vertices: np.ndarray, faces: np.ndarray) -> list[bytes]:
    """One key per face of a mesh (``vertices : (n, 3)``, ``faces : (m, 3)``): its three vertices' coordinates
    (float64 bytes), turned so that the lexicographically least vertex comes first (the orientation kept)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    order = np.lexsort((v[:, 2], v[:, 1], v[:, 0]))
    rank = np.empty(len(v), dtype=np.int64)
    rank[order] = np.arange(len(v))
    first = np.argmin(rank[f], axis=1)
    turned = np.take_along_axis(f, (first[:, None] + np.arange(3)[None]) % 3, axis=1)
    rows = np.ascontiguousarray(v[turned].reshape(len(f), 9))
    return [r.tobytes() for r in rows]


def _replacements(rec: np.ndarray, tri: np.ndarray, dropped: np.ndarray, added: np.ndarray, added_rec: np.ndarray,
                  offset: int) -> tuple[np.ndarray, np.ndarray]:
    """Per old triangle (``rec : (m, 16)`` records, ``tri : (m, 3, 3)``, ``dropped : (m,)`` bool) the added triangles
    ``added : (a, 3, 3)`` (records ``added_rec : (a, 16)``) in its plane whose bounds overlap its own: CSR
    ``start : (m + 1,)`` int64 and ``ids`` int64, indices into the new table, where the added ones start at
    ``offset``."""
    m = len(tri)
    start = np.zeros(m + 1, dtype=np.int64)
    di = np.flatnonzero(dropped)
    if len(di) == 0 or len(added) == 0:
        return start, np.zeros(0, dtype=np.int64)
    same = np.abs(rec[di, 9:12] @ added_rec[:, 9:12].T - 1.0) < _PLANE_TOL
    same &= np.abs(rec[di, 15][:, None] - added_rec[None, :, 15]) < _PLANE_TOL
    rows, cols = np.nonzero(same)  # row-major: grouped by dropped triangle, in index order
    a, b = triangle_boxes(tri[di])[rows], triangle_boxes(added)[cols]
    ok = np.all((a[:, 0] <= b[:, 1] + _PLANE_TOL) & (a[:, 1] >= b[:, 0] - _PLANE_TOL), axis=1)
    start[1:] = np.cumsum(np.bincount(di[rows[ok]], minlength=m))
    return start, (cols[ok] + offset).astype(np.int64)


def _touching(tri: np.ndarray, mask: np.ndarray, grid: Grid, pad: float, cell: int = 4) -> np.ndarray:
    """Indices ``(k,)`` int64 of the triangles ``tri : (m, 3, 3)`` whose bounds grown by ``pad`` (m) may hold a voxel
    of ``mask : grid.shape`` bool: those whose voxel box (the one the kernel's band visits) meets a block of ``cell``^3
    voxels that holds one (a summed-volume table of the blocks; more triangles than needed, never fewer)."""
    if len(tri) == 0 or not mask.any():
        return np.zeros(0, dtype=np.int64)
    shape = np.asarray(grid.shape)
    o, h = grid.bounds[0], grid.spacing
    lo = np.clip(np.ceil((tri.min(axis=1) - pad - o) / h), 0, shape - 1).astype(np.int64)
    hi = np.clip(np.floor((tri.max(axis=1) + pad - o) / h), -1, shape - 1).astype(np.int64)
    nb = -(-shape // cell)
    padded = np.zeros(tuple(nb * cell), dtype=bool)
    padded[: shape[0], : shape[1], : shape[2]] = mask
    blocks = padded.reshape(nb[0], cell, nb[1], cell, nb[2], cell).any(axis=(1, 3, 5))
    sat = np.zeros(tuple(nb + 1), dtype=np.int32)
    sat[1:, 1:, 1:] = blocks.astype(np.int32).cumsum(0).cumsum(1).cumsum(2)
    a, b = lo // cell, np.maximum(hi, 0) // cell + 1  # blocks [a, b) in the table's shifted indices
    total = (sat[b[:, 0], b[:, 1], b[:, 2]] - sat[a[:, 0], b[:, 1], b[:, 2]] - sat[b[:, 0], a[:, 1], b[:, 2]]
             - sat[b[:, 0], b[:, 1], a[:, 2]] + sat[a[:, 0], a[:, 1], b[:, 2]] + sat[a[:, 0], b[:, 1], a[:, 2]]
             + sat[b[:, 0], a[:, 1], a[:, 2]] - sat[a[:, 0], a[:, 1], a[:, 2]])
    empty = np.any(hi < lo, axis=1)
    return np.flatnonzero((total > 0) & ~empty).astype(np.int64)


class IncrementalSDF:
    """The SDF of a closed mesh on ``grid`` (see the module doc): :meth:`full` computes it whole (the values of
    :func:`mesh_sdf_grid`, as float32; with ``truncation``, the exact SDF clamped to +-truncation), :meth:`update` from
    the last one. Needs the C kernel."""

    def __init__(self, grid: Grid, band_voxels: float = SDF_BAND_VOXELS,
                 max_share: float = SDF_INCREMENTAL_MAX_SHARE, max_reset: float = SDF_INCREMENTAL_MAX_RESET,
                 truncation: float | None = None) -> None:
        lib = _native.load()
        if lib is None:
            raise GeometryInputError("expected the SDF's C kernel for the incremental SDF, got no C compiler")
        if truncation is not None and not (np.isfinite(truncation) and truncation > 0):
            raise GeometryInputError(f"expected a positive finite truncation (m) or None, got {truncation}")
        self._lib = lib
        self.grid = grid
        #: the clamp (m) of a truncated SDF (see the module doc), None for the whole SDF
        self.truncation = None if truncation is None else float(truncation)
        # the exact band: the truncation itself for the truncated SDF (exact wherever it is not clamped)
        self.band = float(band_voxels * grid.spacing.max()) if truncation is None else float(truncation)
        self._reset_d2 = np.inf if truncation is None else self.band * self.band
        #: the truncated band visits only the voxels that may lie within it of a triangle (False: the whole voxel boxes,
        #: the same values; for the tests)
        self.trim = True
        self.max_share, self.max_reset = float(max_share), float(max_reset)
        self._o = np.ascontiguousarray(grid.bounds[0], dtype=np.float64)
        self._h = np.ascontiguousarray(grid.spacing, dtype=np.float64)
        self._s = np.asarray(grid.shape, dtype=np.int64)
        self.n = int(np.prod(grid.shape))
        self.tri = np.zeros((0, 3, 3))
        self.rec = np.zeros((0, _native.TREC))
        self.keys: list[bytes] = []
        self.d2 = np.full(self.n, np.inf)
        self.best = np.full(self.n, -1, dtype=np.int64)
        self._inside = np.zeros(self.n, dtype=np.uint8)
        self._out = np.zeros(self.n, dtype=np.float32)
        self._queue = np.empty(self.n, dtype=np.int64)
        self.valid = False
        self.stats: dict[str, float | str] = {}

    def full(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """The SDF of the mesh ``vertices : (n, 3)``, ``faces : (m, 3)`` computed whole -> ``grid.shape`` float32 (m);
        it becomes the state that :meth:`update` starts from."""
        t0 = time.perf_counter()
        self.valid = False
        tri = np.ascontiguousarray(np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)])
        if self.truncation is not None:  # the band alone, from the clamp: exact there, nothing propagated beyond
            rec = self._records(tri)
            d2 = np.full(self.n, self._reset_d2)
            best = np.full(self.n, -1, dtype=np.int64)
            ids = np.arange(len(tri), dtype=np.int64)
            self._lib.sdf_tband(tri.reshape(-1), rec, ids, len(ids), self._o, self._h, self._s, self.band, 0,
                                int(self.trim), d2, best, np.zeros(self.n, dtype=np.uint8))
        else:
            d2, best, rec = _native.band_and_sweep(tri, self._o, self._h, self.grid.shape, self.band,
                                                   SDF_SWEEP_ROUNDS)
            if np.isinf(d2).any():  # no voxel in the band: the full path raises its error
                mesh_sdf_grid(vertices, faces, self.grid)
        self.tri, self.rec, self.d2, self.best = tri, rec.reshape(-1, _native.TREC), d2, best
        self.keys = triangle_keys(vertices, faces)
        self._sign_all(tri)
        self.valid = True
        self.stats = {"path": "full", "seconds": time.perf_counter() - t0, "triangles": float(len(tri))}
        return self._out.reshape(self.grid.shape).copy()

    def update(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """The SDF of the mesh ``vertices : (n, 3)``, ``faces : (m, 3)`` -> ``grid.shape`` float32 (m), from the last
        one (see the module doc). ``stats`` says what it did: ``path`` (``incremental``, ``full`` or ``unchanged``),
        triangles dropped and added, voxels reset, changed and processed, seconds per stage."""
        t0 = time.perf_counter()
        if not self.valid or len(self.tri) == 0 or len(faces) == 0:
            return self.full(vertices, faces)
        keys = triangle_keys(vertices, faces)
        index = {k: i for i, k in enumerate(keys)}
        keep = np.fromiter((k in index for k in self.keys), dtype=bool, count=len(self.keys))
        kept_keys = set(self.keys).intersection(index)
        take = np.fromiter((k not in kept_keys for k in keys), dtype=bool, count=len(keys))
        dropped, n_added = int(len(keep) - np.count_nonzero(keep)), int(np.count_nonzero(take))
        if dropped == 0 and n_added == 0:
            self.stats = {"path": "unchanged", "seconds": time.perf_counter() - t0}
            return self._out.reshape(self.grid.shape).copy()
        if dropped > self.max_share * len(self.tri):
            out = self.full(vertices, faces)
            self.stats.update(reason="share", dropped=float(dropped))
            return out
        self.valid = False  # until this update is through (a failure leaves the next call a full one)
        new = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
        kept = np.flatnonzero(keep)
        remap = np.full(len(self.tri), -1, dtype=np.int64)
        remap[kept] = np.arange(len(kept))
        added = np.ascontiguousarray(new[take])
        added_rec = self._records(added).reshape(-1, _native.TREC)
        tri = np.ascontiguousarray(np.concatenate([self.tri[kept], added]))
        rec = np.ascontiguousarray(np.concatenate([self.rec[kept], added_rec]))
        start, cands = _replacements(self.rec, self.tri, ~keep, added, added_rec, len(kept))
        lib, o, h, s, d2, best = self._lib, self._o, self._h, self._s, self.d2, self.best
        flat_rec = rec.reshape(-1)
        mark = np.zeros(self.n, dtype=np.uint8)
        last = np.full(len(self.tri), -1, dtype=np.int64)
        lib.sdf_remap(self.n, remap, start, cands, flat_rec, o, h, s, self._reset_d2, d2, best, mark, last)
        resets = int(np.count_nonzero(mark & 1))
        if resets > self.max_reset * self.n:  # most voxels lost their triangle: the sweeps are cheaper
            out = self.full(vertices, faces)
            self.stats.update(reason="reset", reset_voxels=float(resets))
            return out
        t1 = time.perf_counter()
        flat = tri.reshape(-1)
        ids = np.arange(len(kept), len(tri), dtype=np.int64)
        self._band(flat, flat_rec, ids, 0, mark)
        # the kept triangles whose band holds a reset voxel (only they can be nearest to one there)
        near = self._touching(tri[: len(kept)], mark)
        self._band(flat, flat_rec, near, 1, mark)
        t2 = time.perf_counter()
        processed = 0
        if self.truncation is None:  # the truncated SDF is exact from the band alone: nothing to propagate
            processed = lib.sdf_propagate(flat_rec, o, h, s, self.band, d2, best, mark, self._queue)
        t3 = time.perf_counter()
        if processed < 0:
            out = self.full(vertices, faces)
            self.stats.update(reason="unreached")
            return out
        self.keys = [self.keys[i] for i in kept] + [k for k, t in zip(keys, take, strict=True) if t]
        self._sign_change(self.tri, np.flatnonzero(~keep), tri, ids, mark)
        self.tri, self.rec = tri, rec
        self.valid = True
        self.stats = {"path": "incremental", "seconds": time.perf_counter() - t0, "dropped": float(dropped),
                      "added": float(n_added), "near": float(len(near)), "processed": float(processed),
                      "reset_voxels": float(np.count_nonzero(mark & 1)),
                      "changed_voxels": float(np.count_nonzero(mark & 3)), "prepare_s": t1 - t0, "band_s": t2 - t1,
                      "propagate_s": t3 - t2, "sign_s": time.perf_counter() - t3}
        return self._out.reshape(self.grid.shape).copy()

    def __deepcopy__(self, memo: dict[int, Any]) -> IncrementalSDF:
        """A copy that updates on its own (the loaded kernel shared)."""
        new = object.__new__(IncrementalSDF)
        for key, value in self.__dict__.items():
            setattr(new, key, value if key == "_lib" else copy.deepcopy(value, memo))
        return new

    def _band(self, tri: np.ndarray, rec: np.ndarray, ids: np.ndarray, only_dirty: int, mark: np.ndarray) -> None:
        """The band of the table's triangles ``ids`` (flat ``tri``, ``rec``) into ``d2``, ``best``: over the voxels
        marked reset only (``only_dirty``), improved ones marked 2."""
        if self.truncation is None:
            self._lib.sdf_band_ids(tri, rec, ids, len(ids), self._o, self._h, self._s, self.band, only_dirty, self.d2,
                                   self.best, mark)
        else:
            self._lib.sdf_tband(tri, rec, ids, len(ids), self._o, self._h, self._s, self.band, only_dirty,
                                int(self.trim), self.d2, self.best, mark)

    def _touching(self, tri: np.ndarray, mark: np.ndarray, cell: int = 4) -> np.ndarray:
        """:func:`_touching` of ``tri : (m, 3, 3)`` and the voxels marked reset (``mark & 1``) in C: the same set."""
        blocks = np.empty(int(np.prod(-(-self._s // cell))), dtype=np.uint8)
        ids = np.empty(len(tri), dtype=np.int64)
        count = self._lib.sdf_touching(np.ascontiguousarray(tri).reshape(-1), len(tri), self._o, self._h, self._s,
                                       self.band, mark, cell, blocks, ids)
        return ids[:count]

    def _records(self, tri: np.ndarray) -> np.ndarray:
        """The kernel's records of ``tri : (m, 3, 3)``; the truncated SDF takes slivers as their edges (exact there)."""
        return _native.triangle_records(tri, 0.0 if self.truncation is None else SDF_SLIVER_TOL)

    def _sign_all(self, tri: np.ndarray) -> None:
        """The parity of ``tri : (m, 3, 3)`` and every signed float32 value."""
        inside = _native.parity_inside(tri, self._o, self._h, self.grid.shape, _RAY_JITTER)
        assert inside is not None
        self._signed(1, inside.view(np.uint8), np.zeros(1, dtype=np.uint8))

    def _sign_change(self, old: np.ndarray, dropped: np.ndarray, new: np.ndarray, added: np.ndarray,
                     mark: np.ndarray) -> None:
        """The parity after the triangles ``old[dropped]`` went and ``new[added]`` came (``(m, 3, 3)`` tables, int64
        indices): the last parity flipped where their crossings below a voxel are odd in number (parity is a sum mod 2
        over the triangles: the same as computed whole for the new table); the signed values where the value
        (``mark & 3``) or the sign changed."""
        nx, ny, nz = self.grid.shape
        counts = np.zeros(nx * ny * (nz + 1), dtype=np.int32)
        touched = np.zeros(nx * ny, dtype=np.uint8)
        for tri, ids in ((old, dropped), (new, added)):
            self._lib.sdf_parity_count(np.ascontiguousarray(tri).reshape(-1), np.ascontiguousarray(ids, dtype=np.int64),
                                       len(ids), self._o, self._h, self._s, _RAY_JITTER[0], _RAY_JITTER[1], counts,
                                       touched)
        inside = self._inside.copy()
        self._lib.sdf_parity_flip(self._s, counts, touched, inside)
        self._signed(0, inside, mark)

    def _signed(self, everything: int, inside: np.ndarray, mark: np.ndarray) -> None:
        """The signed float32 values from the squared distances and ``inside : (n,)`` uint8: all (``everything``) or
        where ``mark & 3`` or the sign changed; ``_inside`` takes ``inside``."""
        if self.truncation is None:
            self._lib.sdf_signed_update(self.n, everything, self.d2, inside, self._inside, mark, self._out)
        else:
            self._lib.sdf_tsigned_update(self.n, everything, self.band, self.d2, inside, self._inside, mark, self._out)
