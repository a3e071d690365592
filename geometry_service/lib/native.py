"""The SDF kernel in C (``_native/sdf_kernel.c``), built on first use with the system C compiler.

numpy alone needed 150-700 ms for a 64^3 SDF of a 30-segment state (2,400 triangles) and still erred by 5 mm
far from the surface (bench/geometry_sdf.py); the loops below take about 50 ms and are exact to 0.25 mm.
Built and cached by the kit's :func:`services.native.build_and_load` (``$DEEPBUILDER_CACHE``, named by the hash of
the source, the flags and the CPU model, so a change rebuilds). No compiler: :func:`load` returns None and
:mod:`sdf` takes its numpy path.
"""

from __future__ import annotations

import ctypes
import logging
import time
from pathlib import Path

import numpy as np

from services.native import build_and_load

logger = logging.getLogger(__name__)

_SOURCE = Path(__file__).with_name("_native") / "sdf_kernel.c"
_lib: ctypes.CDLL | None = None
_tried = False

_D = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_L = np.ctypeslib.ndpointer(dtype=np.int64, flags="C_CONTIGUOUS")
_I = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")
_U8 = np.ctypeslib.ndpointer(dtype=np.uint8, flags="C_CONTIGUOUS")
_F = np.ctypeslib.ndpointer(dtype=np.float32, flags="C_CONTIGUOUS")


#: doubles per triangle record (``TREC`` in the C; :func:`triangle_records`)
TREC = 16

_FLAGS = ("-O3", "-march=native", "-fPIC", "-shared")


def load() -> ctypes.CDLL | None:
    """The compiled kernel, building it when needed; None when no C compiler is available."""
    global _lib, _tried
    if _lib is not None or _tried:
        return _lib
    _tried = True
    lib = build_and_load(_SOURCE, _FLAGS)
    if lib is None:
        logger.warning("no SDF kernel: the SDF uses its slower numpy path")
        return None
    lib.sdf_band.argtypes = [_D, _D, ctypes.c_long, _D, _D, _L, ctypes.c_double, _D, _L]
    lib.sdf_band.restype = None
    lib.sdf_sweep.argtypes = [_D, _D, _D, _L, ctypes.c_int, ctypes.c_int, ctypes.c_double, _D, _L]
    lib.sdf_sweep.restype = None
    lib.sdf_parity.argtypes = [_D, ctypes.c_long, _D, _D, _L, ctypes.c_double, ctypes.c_double, _I, _U8]
    lib.sdf_parity.restype = None
    lib.sdf_column_tops.argtypes = [_D, ctypes.c_long, _D, _D, _L, ctypes.c_double, ctypes.c_double, _D]
    lib.sdf_column_tops.restype = None
    lib.sdf_remap.argtypes = [ctypes.c_long, _L, _L, _L, _D, _D, _D, _L, ctypes.c_double, _D, _L, _U8, _L]
    lib.sdf_remap.restype = None
    lib.sdf_band_ids.argtypes = [_D, _D, _L, ctypes.c_long, _D, _D, _L, ctypes.c_double, ctypes.c_int, _D, _L, _U8]
    lib.sdf_band_ids.restype = None
    lib.sdf_propagate.argtypes = [_D, _D, _D, _L, ctypes.c_double, _D, _L, _U8, _L]
    lib.sdf_propagate.restype = ctypes.c_long
    lib.sdf_signed_update.argtypes = [ctypes.c_long, ctypes.c_int, _D, _U8, _U8, _U8, _F]
    lib.sdf_signed_update.restype = None
    lib.sdf_parity_count.argtypes = [_D, _L, ctypes.c_long, _D, _D, _L, ctypes.c_double, ctypes.c_double, _I, _U8]
    lib.sdf_parity_count.restype = None
    lib.sdf_parity_flip.argtypes = [_L, _I, _U8, _U8]
    lib.sdf_parity_flip.restype = None
    lib.sdf_tband.argtypes = [_D, _D, _L, ctypes.c_long, _D, _D, _L, ctypes.c_double, ctypes.c_int, ctypes.c_int, _D,
                              _L, _U8]
    lib.sdf_tband.restype = None
    lib.sdf_tsigned_update.argtypes = [ctypes.c_long, ctypes.c_int, ctypes.c_double, _D, _U8, _U8, _U8, _F]
    lib.sdf_tsigned_update.restype = None
    lib.sdf_touching.argtypes = [_D, ctypes.c_long, _D, _D, _L, ctypes.c_double, _U8, ctypes.c_int, _U8, _L]
    lib.sdf_touching.restype = ctypes.c_long
    _lib = lib
    return lib


def triangle_records(tri: np.ndarray, sliver: float = 0.0) -> np.ndarray:
    """The kernel's per-triangle record of ``tri : (m, 3, 3)`` -> ``(m * 16,)`` float64: a, ab = b - a, ac = c - a,
    the unit normal (zero for a degenerate triangle, whose distance the kernel takes to its nearest edge), ab.ab,
    ab.ac, ac.ac and normal.a (``TREC`` in the C). Degenerate: no area, or with ``sliver`` > 0 twice the area at most
    ``sliver`` times the longest edge squared (a sliver, whose normal is rounding: Ericson's regions misplace points
    near it, by up to 0.02 mm in the printing scene's meshes)."""
    tri = np.asarray(tri, dtype=np.float64)
    a, ab, ac = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    cross = np.cross(ab, ac)
    norm = np.linalg.norm(cross, axis=1, keepdims=True)
    degenerate = norm[:, 0] <= 1e-300
    if sliver > 0:
        bc = ac - ab
        longest = np.max([np.einsum("ij,ij->i", e, e) for e in (ab, ac, bc)], axis=0)
        degenerate |= norm[:, 0] <= sliver * longest
    n = np.where(degenerate[:, None], 0.0, cross / np.where(degenerate[:, None], 1.0, norm))
    dots = np.column_stack([np.einsum("ij,ij->i", ab, ab), np.einsum("ij,ij->i", ab, ac),
                            np.einsum("ij,ij->i", ac, ac), np.einsum("ij,ij->i", n, a)])
    return np.ascontiguousarray(np.hstack([a, ab, ac, n, dots]), dtype=np.float64).reshape(-1)


def signed_grid(tri: np.ndarray, origin: np.ndarray, spacing: np.ndarray, shape: tuple[int, int, int],
                band: float, jitter: tuple[float, float], rounds: int = 1,
                diagonals: bool = False, timings: dict[str, float] | None = None) -> np.ndarray | None:
    """Signed distance (shape) of a closed mesh ``tri : (m, 3, 3)`` on a grid, or None without the kernel.
    ``timings``, when given, receives the seconds of each stage (``band``, ``sweep``, ``parity``, ``total``)."""
    lib = load()
    if lib is None:
        return None
    t0 = time.perf_counter()
    d2, _, _ = band_and_sweep(tri, origin, spacing, shape, band, rounds, diagonals, timings)
    t3 = time.perf_counter()
    inside = parity_inside(tri, origin, spacing, shape, jitter)
    assert inside is not None
    t4 = time.perf_counter()
    dist = np.sqrt(d2)
    out = np.where(inside, -dist, dist).reshape(shape)
    if timings is not None:
        timings.update(parity=t4 - t3, total=time.perf_counter() - t0)
    return out


def band_and_sweep(tri: np.ndarray, origin: np.ndarray, spacing: np.ndarray, shape: tuple[int, int, int],
                   band: float, rounds: int = 1, diagonals: bool = False, timings: dict[str, float] | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's unsigned stages for ``tri : (m, 3, 3)``: the squared distances ``(n,)`` float64 (m^2), the
    index of each voxel's closest triangle found ``(n,)`` int64 and the triangle records ``(m * 16,)``. The kernel
    must be loaded (:func:`load` not None)."""
    lib = load()
    assert lib is not None
    t0 = time.perf_counter()
    n = int(np.prod(shape))
    d2 = np.full(n, np.inf)
    best = np.full(n, -1, dtype=np.int64)
    t = np.ascontiguousarray(tri, dtype=np.float64).reshape(-1)
    o = np.ascontiguousarray(origin, dtype=np.float64)
    h = np.ascontiguousarray(spacing, dtype=np.float64)
    s = np.asarray(shape, dtype=np.int64)
    rec = triangle_records(tri)
    lib.sdf_band(t, rec, len(tri), o, h, s, float(band), d2, best)
    t1 = time.perf_counter()
    lib.sdf_sweep(rec, o, h, s, int(rounds), int(diagonals), float(band), d2, best)
    if timings is not None:
        timings.update(band=t1 - t0, sweep=time.perf_counter() - t1)
    return d2, best, rec


def parity_inside(tri: np.ndarray, origin: np.ndarray, spacing: np.ndarray, shape: tuple[int, int, int],
                  jitter: tuple[float, float]) -> np.ndarray | None:
    """Inside mask ``(n,)`` bool of a closed mesh ``tri : (m, 3, 3)`` by parity along +z; None without the kernel."""
    lib = load()
    if lib is None:
        return None
    n = int(np.prod(shape))
    counts = np.zeros(int(shape[0] * shape[1] * (shape[2] + 1)), dtype=np.int32)
    inside = np.zeros(n, dtype=np.uint8)
    lib.sdf_parity(np.ascontiguousarray(tri, dtype=np.float64).reshape(-1), len(tri),
                   np.ascontiguousarray(origin, dtype=np.float64), np.ascontiguousarray(spacing, dtype=np.float64),
                   np.asarray(shape, dtype=np.int64), float(jitter[0]), float(jitter[1]), counts, inside)
    return inside.view(bool)  # 0 / 1 bytes: a bool view without a copy (.view(np.uint8) gives them back)


def column_tops(tri: np.ndarray, origin: np.ndarray, spacing: np.ndarray, shape: tuple[int, int, int],
                jitter: tuple[float, float]) -> np.ndarray | None:
    """The highest crossing z of ``tri : (m, 3, 3)`` per vertical line through the grid's voxel columns
    ``(shape[0], shape[1])``, -inf where a line crosses nothing; None without the kernel."""
    lib = load()
    if lib is None:
        return None
    tops = np.full(int(shape[0] * shape[1]), -np.inf)
    t = np.ascontiguousarray(tri, dtype=np.float64).reshape(-1)
    lib.sdf_column_tops(t, len(tri), np.ascontiguousarray(origin, dtype=np.float64),
                        np.ascontiguousarray(spacing, dtype=np.float64), np.asarray(shape, dtype=np.int64),
                        float(jitter[0]), float(jitter[1]), tops)
    return tops.reshape(int(shape[0]), int(shape[1]))
