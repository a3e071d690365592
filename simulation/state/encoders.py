"""State encoders of case study B (3D printing): a 64^3 signed distance field in, the agent's state out.

After every action the printing scene computes the SDF of the state mesh over the play volume
(``geometry_service.lib.sdf.mesh_sdf_grid``: ``(64, 64, 64)`` float, metres, negative inside) and encodes it here,
in the simulation worker, so that the reply carries the encoded values and not the 1 MiB grid (an encoder with
``needs_sdf`` False, ``heights16``, reads the state mesh instead and no SDF is computed). The paper (3.2,
"State compression R2", Fig. 12) compares a convolutional autoencoder (CAE-144, CAE-256) with CANDECOMP/PARAFAC
tensor decompositions (CP-1, CP-4, CP-12) and chooses CAE-144. All of them are here, plus the raw SDF:

=========  ============  =======================================================================================
name       values out    what
=========  ============  =======================================================================================
``raw``    64^3          the SDF itself, for users with their own encoder (wire form: float16, base64)
``cp1``    3 x 64 x 1    CP rank 1 (the three factor matrices, normalised: see :class:`CPEncoder`); no weights
``cp4``    3 x 64 x 4    CP rank 4 (768 values); no weights
``cp12``   3 x 64 x 12   CP rank 12 (2304 values); no weights
``cp4t``   3 x 64 x 4    CP rank 4 of the SDF truncated at 3 voxels (``clip(sdf, -t, t)``, t = 3 of the grid's
                         largest voxel edge: 24.8 mm on the printing scene's grid, the shipped ``cae144``'s), so that
                         the scene computes only the band (issue 34); no weights, needs the grid's extent
``cae144`` 144           the paper's CAE bottleneck (:mod:`simulation.state.cae`); shipped weights or a file;
                         standardised per unit by the training states' mean and std where the file holds them
                         (the shipped ones do: ``deepbuilder cae standardise``)
``cae256`` 256           the same with a 256-wide bottleneck; shipped weights or a file
``heights16`` 16 x 16    not the paper's: the structure's height field, per cell of a 16 x 16 grid over the play
                         field the z of its highest surface (:class:`HeightsEncoder`); no weights
=========  ============  =======================================================================================

Shipped weights: ``cae144`` / ``cae256`` without a ``weights`` path load the project's trained weights,
``simulation/state/weights/cae<latent>.pt`` (:data:`SHIPPED_WEIGHTS_DIR`; their recipe, seed, metrics and hash are
in the file, read by :func:`simulation.state.cae.load_weights`, and listed in that folder's README), so that the
printing env needs no training; where no file is shipped for a latent size, a ``ValueError`` says so. ``raw`` and the
``cp`` encoders need no weights.

Noise: the paper adds Gaussian noise to the state (against overfitting and to prepare the policy for inaccurate
measurements). That is done client-side, by the agent, on the values it receives; the encoders here are
deterministic and the worker's reply carries the clean encoding (so that replay, evaluation and execution can each
choose their own noise).

Wire form (``Encoder.to_wire`` / :func:`from_wire`): a JSON-ready dict ``{"encoder", "shape", "dtype", ...}``:
``dtype "float32"`` with ``"values"`` (a list of floats, the exact float32 values) for the small encodings, and
``dtype "float16"`` with ``"base64"`` (little-endian float16 bytes) for the raw grid: 64^3 float16 is 512 KiB,
about 700 KB as base64, where a JSON float list of it is about 5.5 MB.

Threads: the CP encoder is BLAS-bound; with OpenBLAS's default of one thread per core, a worker on a loaded
machine waits on its threads (cp4 122 ms p50 at load 5 against 61 ms with one thread, bench/printing_encoders.py):
run workers with ``OPENBLAS_NUM_THREADS=1`` (one worker per core). torch's own pool does not suffer so.

Memory: torch (the CAE) is imported only when such an encoder is made, so that a worker with the ``raw`` or ``cp``
encoder does not load torch (an idle worker must stay under 150 MB); the CP encoder needs numpy only (its ALS is
:func:`cp_als`). RSS of a fresh process that made the encoder and encoded one grid (``bench/printing_encoders.py``,
2026-12-16): raw 31 MB, cp4 33 MB (87 MB while it used tensorly), cae144 247 MB (torch), so a worker with a CAE
encoder does not meet the 150 MB target.
"""

from __future__ import annotations

import base64
import binascii
import logging
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from simulation.state.cae import Autoencoder, CAEMetadata

logger = logging.getLogger(__name__)

#: the encoder names :func:`make_encoder` knows
ENCODERS: tuple[str, ...] = ("raw", "cp1", "cp4", "cp12", "cp4t", "cae144", "cae256", "heights16")
#: the truncation of a ``cp<rank>t`` encoder in voxels (of the grid's largest voxel edge): the shipped CAE-144's
CP_TRUNCATION_VOXELS = 3
#: where the project's trained CAE weights ship (``cae144.pt``, ``cae256.pt``; see its README)
SHIPPED_WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
#: the grid the paper encodes (and the only one the CAE architecture takes)
DEFAULT_GRID_SHAPE: tuple[int, int, int] = (64, 64, 64)
#: largest number of values :func:`from_wire` accepts (the largest SDF grid the geometry library computes)
MAX_WIRE_VALUES = 128**3
#: largest magnitude float16 holds; the raw wire form refuses SDF values beyond it
FLOAT16_MAX = float(np.finfo(np.float16).max)

#: CP-ALS iterations, chosen by measurement (``bench/printing_encoders.py --threads 1 --sweep``: 10 real SDFs of
#: grown states of 5-30 segments, 64^3, float32, tol 0). Mean relative reconstruction error ||x - x_hat|| / ||x||
#: after 1 / 2 / 5 / 10 / 20 / 100 iterations -- rank 1: 0.346 throughout (converged after one);
#: rank 4: 0.244 / 0.161 / 0.122 / 0.116 / 0.110 / 0.106; rank 12: 0.223 / 0.076 / 0.052 / 0.047 / 0.044 / 0.040.
#: Encode p50 for 1 / 10 / 20 / 100 iterations on the shared 2-core box at load 5 with one BLAS thread:
#: rank 4: 37 / 68 / 108 / 552 ms; rank 12: 40 / 92 / 196 / 480 ms (about 3-4x what the same takes at load 2, where
#: the SDF itself takes 45-50 ms). 10 iterations are within 10-17 % of the error of 100 for a sixth of the time;
#: 20 would buy another 5 % for twice the time.
CP_N_ITER_MAX = 10
#: CP-ALS stops early when the relative reconstruction error changes by less than this between iterations
#: (rank 1 converges after one or two iterations; ranks 4 and 12 still improve by > 1e-4 at iteration 10).
CP_TOL = 1e-5


class Encoder(ABC):
    """An SDF state encoder: ``encode(sdf : grid_shape) -> (size,)`` float32, deterministic.

    ``name`` is the name :func:`make_encoder` knows it by, ``size`` the number of values out, ``grid_shape``
    the SDF grid it takes (``(64, 64, 64)`` for the paper's).
    """

    name: str
    size: int
    grid_shape: tuple[int, int, int]
    #: False where the encoder reads the state mesh itself (:meth:`encode_mesh`), so that the scene computes no SDF
    needs_sdf: bool = True

    @property
    def truncation(self) -> float | None:
        """The clamp (m) of the SDF the encoder reads: it reads ``clip(sdf, -truncation, truncation)`` and nothing of
        the field beyond, so that the scene computes only the band (issue 34); None where it reads the whole SDF."""
        return None

    @abstractmethod
    def encode(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf : grid_shape`` (float, metres) -> ``(size,)`` float32."""

    def encode_mesh(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """The state mesh (``vertices : (n, 3)``, ``faces : (m, 3)``) -> ``(size,)`` float32, where ``needs_sdf``
        is False."""
        raise NotImplementedError(f"the {self.name!r} encoder reads an SDF, not a mesh")

    def decode(self, z: np.ndarray) -> np.ndarray:
        """``z : (size,)`` -> an approximation of the SDF, ``grid_shape`` float32 (where the encoder can)."""
        raise NotImplementedError(f"the {self.name!r} encoder cannot decode")

    def parameters(self) -> dict[str, Any]:
        """The settings that define the encoding (JSON-ready)."""
        return {}

    def describe(self) -> dict[str, Any]:
        """``{"name", "size", "grid_shape", "parameters"}`` (and ``"weights_sha256"`` where there are weights)."""
        return {"name": self.name, "size": self.size, "grid_shape": list(self.grid_shape),
                "parameters": self.parameters()}

    def to_wire(self, z: np.ndarray) -> dict[str, Any]:
        """``z : (size,)`` -> ``{"encoder", "shape": [size], "dtype": "float32", "values": [...]}`` (JSON-ready).

        The values are the exact float32 values (as Python floats); :func:`from_wire` gives them back bit for bit.
        """
        v = self._check_z(z)
        return {"encoder": self.name, "shape": [self.size], "dtype": "float32", "values": v.tolist()}

    def _check_sdf(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf : grid_shape`` -> the same as float32 (C order), or ValueError."""
        a = np.asarray(sdf)
        if a.shape != self.grid_shape:
            raise ValueError(f"{self.name}: expected an SDF of shape {self.grid_shape}, got {a.shape}")
        a = np.ascontiguousarray(a, dtype=np.float32)
        if not np.isfinite(a).all():
            raise ValueError(f"{self.name}: expected finite SDF values, got {int((~np.isfinite(a)).sum())} "
                             "NaN or infinite")
        return a

    def _check_z(self, z: np.ndarray) -> np.ndarray:
        """``z : (size,)`` -> the same as float32, or ValueError."""
        a = np.asarray(z)
        if a.shape != (self.size,):
            raise ValueError(f"{self.name}: expected {self.size} values of shape ({self.size},), got shape "
                             f"{a.shape}")
        a = np.ascontiguousarray(a, dtype=np.float32)
        if not np.isfinite(a).all():
            raise ValueError(f"{self.name}: expected finite values, got {int((~np.isfinite(a)).sum())} "
                             "NaN or infinite")
        return a


class RawEncoder(Encoder):
    """``raw``: the SDF itself, flattened (``size = prod(grid_shape)``), for users with their own encoder.

    ``encode(sdf : grid_shape) -> (size,)`` float32 (x-major, as the grid); ``decode`` reshapes. Its wire form is
    float16 in base64 with ``"shape": grid_shape`` (a 64^3 float32 SDF is 1 MiB; float16 keeps about 3 decimal
    digits: 0.24 mm at 0.3 m, well under the SDF's own 0.08 mm-plus-voxel accuracy at 5-10 mm voxels).
    """

    name = "raw"

    def __init__(self, grid_shape: Sequence[int] = DEFAULT_GRID_SHAPE) -> None:
        self.grid_shape = _grid_shape(grid_shape)
        self.size = math.prod(self.grid_shape)

    def encode(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf : grid_shape`` -> ``(size,)`` float32, the same values."""
        return self._check_sdf(sdf).reshape(-1)

    def decode(self, z: np.ndarray) -> np.ndarray:
        """``z : (size,)`` -> ``grid_shape`` float32."""
        return self._check_z(np.asarray(z).reshape(-1)).reshape(self.grid_shape)

    def to_wire(self, z: np.ndarray) -> dict[str, Any]:
        """``z : (size,)`` or ``grid_shape`` -> ``{"encoder": "raw", "shape": grid_shape, "dtype": "float16",
        "base64": ...}`` (little-endian float16 bytes, x-major). ValueError beyond float16's range (+-65504)."""
        v = self._check_z(np.asarray(z).reshape(-1))
        peak = float(np.abs(v).max()) if v.size else 0.0
        if peak > FLOAT16_MAX:
            raise ValueError(f"raw: expected SDF values within +-{FLOAT16_MAX:g} for float16, got {peak:g}")
        data = v.astype("<f2").tobytes()
        return {"encoder": self.name, "shape": list(self.grid_shape), "dtype": "float16",
                "base64": base64.b64encode(data).decode("ascii")}


class CPEncoder(Encoder):
    """``cp<rank>``: CANDECOMP/PARAFAC decomposition of the grid at rank ``rank`` (CP-ALS, :func:`cp_als`).

    ``encode(sdf : (n0, n1, n2)) -> (size,)`` with ``size = (n0 + n1 + n2) * rank``: the three factor matrices
    ``A : (n0, rank)``, ``B : (n1, rank)``, ``C : (n2, rank)`` concatenated, each flattened row-major, so that
    ``sdf ~ sum_r A[:, r] o B[:, r] o C[:, r]``; for 64^3 that is 192, 768 and 2304 values for ranks 1, 4 and
    12. ``decode`` rebuilds the grid from them.

    Deterministic and bounded: the initial factors are the leading left singular vectors of the three unfoldings
    (computed from the 64 x 64 Gram matrices: 9 ms at load 2, where tensorly's own ``init="svd"``, an SVD of each
    64 x 4096 unfolding, took 150-180 ms; the same factors up to sign), then at most ``n_iter_max`` ALS iterations
    with tolerance ``tol`` (see ``CP_N_ITER_MAX``).
    CP factors are only defined up to scale (``a, b, c`` -> ``s a, t b, c / (s t)``), sign (flip two of the
    three) and the order of the components; so the factors are normalised: every component gets the same norm
    ``w ** (1/3)`` in all three factors (``w`` its weight), the largest-magnitude entry of ``A[:, r]`` and
    ``B[:, r]`` is made positive (the sign goes to ``C[:, r]``), and components are sorted by decreasing weight.
    The same grid then gives the same values, and grids close to each other give values close to each other
    (but for components of about equal weight, which may swap).

    With ``truncation`` (m; ``cp<rank>t``, issue 34) the decomposition is of ``clip(sdf, -truncation, truncation)``
    (``encode`` clamps; ``decode`` gives the reconstruction of the clamped SDF) and :attr:`truncation` says so, so that
    the printing scene computes only the band of the SDF; without it (``cp<rank>``) the whole SDF, as before.
    """

    def __init__(self, rank: int, grid_shape: Sequence[int] = DEFAULT_GRID_SHAPE, n_iter_max: int = CP_N_ITER_MAX,
                 tol: float = CP_TOL, truncation: float | None = None) -> None:
        self.grid_shape = _grid_shape(grid_shape)
        if not isinstance(rank, int) or isinstance(rank, bool) or not 1 <= rank <= min(self.grid_shape):
            raise ValueError(f"expected a CP rank from 1 to {min(self.grid_shape)} (the smallest grid size), "
                             f"got {rank!r}")
        if not isinstance(n_iter_max, int) or n_iter_max < 1:
            raise ValueError(f"expected n_iter_max >= 1, got {n_iter_max!r}")
        if not tol >= 0:
            raise ValueError(f"expected tol >= 0, got {tol!r}")
        if truncation is not None and not (math.isfinite(truncation) and truncation > 0):
            raise ValueError(f"expected a positive finite truncation (m) or None, got {truncation!r}")
        self.rank, self.n_iter_max, self.tol = rank, n_iter_max, float(tol)
        self._truncation = None if truncation is None else float(truncation)
        self.name = f"cp{rank}" + ("" if truncation is None else "t")
        self.size = sum(self.grid_shape) * rank

    @property
    def truncation(self) -> float | None:
        """The clamp (m) of the SDF decomposed (``cp<rank>t``), None for the whole SDF (``cp<rank>``)."""
        return self._truncation

    def parameters(self) -> dict[str, Any]:
        out: dict[str, Any] = {"rank": self.rank, "n_iter_max": self.n_iter_max, "tol": self.tol, "init": "gram-svd",
                               "dtype": "float32",
                               "normalisation": "balanced norms, max-abs of A and B positive, sorted by weight"}
        if self._truncation is not None:
            out["truncation"] = self._truncation
        return out

    def encode(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf : grid_shape`` -> ``(size,)`` float32: the normalised factors ``A, B, C`` concatenated (of the SDF
        clamped to +-truncation with one)."""
        x = self._check_sdf(sdf)
        t = self._truncation
        if t is not None:
            x = np.clip(x, np.float32(-t), np.float32(t))  # a new array: the caller's SDF stays as it was
        factors = self._decompose(x)
        return np.concatenate([f.reshape(-1) for f in _normalise_cp(factors)]).astype(np.float32)

    def decode(self, z: np.ndarray) -> np.ndarray:
        """``z : (size,)`` -> ``grid_shape`` float32: ``sum_r A[:, r] o B[:, r] o C[:, r]``."""
        a, b, c = self.factors(z)
        return np.einsum("ir,jr,kr->ijk", a, b, c, optimize=True).astype(np.float32)

    def factors(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``z : (size,)`` -> ``A : (n0, rank)``, ``B : (n1, rank)``, ``C : (n2, rank)``."""
        v = self._check_z(z)
        cuts = np.cumsum([n * self.rank for n in self.grid_shape])[:-1]
        a, b, c = (p.reshape(n, self.rank) for p, n in zip(np.split(v, cuts), self.grid_shape, strict=True))
        return a, b, c

    def _decompose(self, x: np.ndarray) -> list[np.ndarray]:
        """CP-ALS of ``x : (n0, n1, n2)`` float32 -> three factors ``(n_i, rank)`` (:func:`cp_als`)."""
        t0 = time.perf_counter()
        init = _gram_svd_init(x, self.rank)
        try:
            out = cp_als(x, init, self.n_iter_max, self.tol)
        except np.linalg.LinAlgError:
            # a grid of lower rank than asked (a plane, a constant) can make the ALS normal equations
            # singular: retry with a ridge of 1e-6 of their scale (each factor column ~ ||x|| ** (1/3))
            ridge = 1e-6 * float(np.linalg.norm(x)) ** (4.0 / 3.0)
            logger.debug("%s: singular ALS step, retrying with l2_reg=%.3g", self.name, ridge)
            out = cp_als(x, init, self.n_iter_max, self.tol, l2_reg=ridge)
        logger.debug("%s: CP-ALS in %.1f ms", self.name, (time.perf_counter() - t0) * 1e3)
        return [np.asarray(f, dtype=np.float64) for f in out]


def cp_als(x: np.ndarray, init: Sequence[np.ndarray], n_iter_max: int, tol: float, l2_reg: float = 0.0
           ) -> list[np.ndarray]:
    """CP-ALS of a 3-way ``x : (n0, n1, n2)`` from factors ``init : [(n_i, rank)] * 3`` -> three factors.

    The algorithm of tensorly's ``parafac`` (unit weights, no normalisation, stopping when the relative
    reconstruction error changes by less than ``tol`` after the second iteration, ``l2_reg`` added to the normal
    equations), written for three modes: the mode-0 and mode-1 MTTKRPs share one product ``x x_3 C``, and no
    unfolding is copied. The same factors as tensorly's to float32 round-off (a test pins it); a cp4 encode takes
    about half the time it took through tensorly (``bench/printing_encoders.py``: 22.4 ms p50 against 45.8, RESULTS).
    Raises ``numpy.linalg.LinAlgError`` on singular normal equations."""
    n0, n1, n2 = x.shape
    a, b, c = (np.array(f, dtype=x.dtype) for f in init)
    rank = a.shape[1]
    ridge = l2_reg * np.eye(rank, dtype=x.dtype) if l2_reg else 0.0
    flat = x.reshape(n0 * n1, n2)
    norm2 = float(np.vdot(x, x))
    norm = math.sqrt(norm2)
    errors: list[float] = []
    for iteration in range(n_iter_max):
        xc = (flat @ c).reshape(n0, n1, rank)  # xc[i, j, r] = sum_k x[i, j, k] c[k, r]
        ctc = c.T @ c
        a = np.linalg.solve(((b.T @ b) * ctc + ridge).T, np.einsum("ijr,jr->ir", xc, b).T).T
        b = np.linalg.solve(((a.T @ a) * ctc + ridge).T, np.einsum("ijr,ir->jr", xc, a).T).T
        gram_ab = (a.T @ a) * (b.T @ b)
        m2 = flat.T @ (a[:, None, :] * b[None, :, :]).reshape(n0 * n1, rank)
        c = np.linalg.solve((gram_ab + ridge).T, m2.T).T
        if not tol:
            continue
        fit2 = float(np.sum(gram_ab * (c.T @ c)))
        errors.append(math.sqrt(abs(norm2 + fit2 - 2.0 * float(np.sum(m2 * c)))) / norm)
        if iteration >= 1 and abs(errors[-2] - errors[-1]) < tol:
            break
    return [a, b, c]


def _gram_svd_init(x: np.ndarray, rank: int) -> list[np.ndarray]:
    """tensorly's ``init="svd"`` computed cheaply: mode ``n``'s factor is the leading ``rank`` left singular
    vectors of the unfolding ``X_(n) : (n_n, prod others)``, from the eigenvectors of ``X_(n) X_(n)^T``
    (``(n_n, n_n)``), sign-fixed (largest-magnitude entry positive); mode 0's scaled by the singular values.
    Returns three ``(n_i, rank)`` float32 arrays.

    The Gram matrices are multiplied in the grid's float32 and only their eigenvectors taken in float64: half the
    time of float64 products (8 against 15 ms on a 64^3 SDF, loaded), the factors within 2e-5 and the cp4
    encoding within 5e-6 of it (relative to the largest value)."""
    n0, n1, n2 = x.shape
    flat = x.reshape(n0 * n1, n2)
    # the Gram matrices of the unfoldings without copying an unfolding (mode 1: one 64 x 64 product per slice)
    grams = (x.reshape(n0, -1) @ x.reshape(n0, -1).T, np.matmul(x, x.transpose(0, 2, 1)).sum(axis=0),
             flat.T @ flat)
    out = []
    for mode, gram in enumerate(grams):
        w, u = np.linalg.eigh(gram.astype(np.float64))
        order = np.argsort(w)[::-1][:rank]
        u = u[:, order]
        s = np.sign(u[np.argmax(np.abs(u), axis=0), np.arange(rank)])
        u = u * np.where(s == 0, 1.0, s)
        if mode == 0:
            u = u * np.sqrt(np.maximum(w[order], 0.0))
        out.append(u.astype(np.float32))
    return out


def _normalise_cp(factors: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Canonical form of CP factors ``[(n_i, rank)] * 3``: balanced norms, signs fixed, sorted by weight."""
    a, b, c = (np.array(f, dtype=np.float64) for f in factors)
    norms = np.stack([np.linalg.norm(f, axis=0) for f in (a, b, c)])  # (3, rank)
    weight = norms.prod(axis=0)
    safe = np.where(norms > 0, norms, 1.0)
    a, b, c = a / safe[0], b / safe[1], c / safe[2]
    rank = a.shape[1]
    for f in (a, b):
        s = np.sign(f[np.argmax(np.abs(f), axis=0), np.arange(rank)])
        s = np.where(s == 0, 1.0, s)
        f *= s
        c *= s
    order = np.argsort(-weight, kind="stable")
    scale = np.cbrt(weight[order])
    return [f[:, order] * scale for f in (a, b, c)]


class HeightsEncoder(Encoder):
    """``heights<n>``: the height field of the structure, ``n x n`` values (x-major): per cell of an ``n x n``
    grid over the SDF grid's x-y extent, the largest z (m, world) of the structure's upper surface over the SDF's
    voxel columns in it, 0 (the table top) where nothing stands; tops above the grid read its top.

    Not one of the paper's encodings: a spatial one that a small policy can read where to print from (the top of a
    tower is the largest value, where it stands its cell), as case A's height-field observation. From an SDF
    (:meth:`encode`) the surface in a column is where the SDF crosses zero below its highest negative voxel (linear
    between the two voxels: to a fraction of a voxel); the printing scene gives it the mesh instead
    (:meth:`encode_mesh`, ``needs_sdf`` False): the exact top of each voxel column by a ray cast
    (:func:`geometry_service.lib.column_tops`, a millisecond where the 64^3 SDF takes 25-50 ms). The two agree
    to a fraction of a voxel; where a column meets the structure only between two voxel layers (an edge, a sliver)
    the mesh's reading sees it and the SDF's may not. Needs the grid's extent (``grid_bounds : (2, 3)``), and ``n``
    must divide the grid's x and y sizes. No decode: it keeps no more than the tops.
    """

    needs_sdf = False

    def __init__(self, n: int, grid_shape: Sequence[int] = DEFAULT_GRID_SHAPE,
                 grid_bounds: Sequence[Sequence[float]] | np.ndarray | None = None) -> None:
        self.grid_shape = _grid_shape(grid_shape)
        nx, ny, nz = self.grid_shape
        if not isinstance(n, int) or n < 1 or nx % n or ny % n:
            raise ValueError(f"expected a heights grid n that divides the SDF grid's x and y sizes {nx}, {ny}, "
                             f"got {n!r}")
        if grid_bounds is None:
            raise ValueError("heights: expected grid_bounds (2, 3) (the SDF grid's extent: its z axis), got None")
        b = np.asarray(grid_bounds, dtype=np.float64)
        if b.shape != (2, 3) or not np.all(np.isfinite(b)) or not b[1, 2] > b[0, 2]:
            raise ValueError(f"heights: expected grid_bounds (2, 3) finite, lower z below upper, got {b.tolist()}")
        self.n, self.bounds = n, b
        self.z = np.linspace(b[0, 2], b[1, 2], nz)
        self.name = f"heights{n}"
        self.size = n * n

    def parameters(self) -> dict[str, Any]:
        return {"n": self.n, "grid_bounds": self.bounds.tolist(), "units": "m (world z), 0 where empty"}

    def encode(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf : grid_shape`` -> ``(n * n,)`` float32, the cells' top z, x-major."""
        x = self._check_sdf(sdf)
        nz = self.grid_shape[2]
        inside = x <= 0.0
        # the highest inside voxel of every column (-1 where none)
        top = np.where(inside.any(axis=2), nz - 1 - np.argmax(inside[:, :, ::-1], axis=2), -1)
        k = np.clip(top, 0, nz - 1)
        above = np.clip(k + 1, 0, nz - 1)
        d0 = np.take_along_axis(x, k[..., None], axis=2)[..., 0]
        d1 = np.take_along_axis(x, above[..., None], axis=2)[..., 0]
        dz = self.z[1] - self.z[0] if nz > 1 else 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where((above > k) & (d1 > d0), -d0 / (d1 - d0), 0.0)
        z = np.where(top >= 0, self.z[k] + np.clip(frac, 0.0, 1.0) * dz, 0.0)
        return self._cells(z)

    def encode_mesh(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """The state mesh (``vertices : (n, 3)``, ``faces : (m, 3)``) -> ``(n * n,)`` float32: per voxel column of
        the SDF grid the exact top (tops above the grid read its top), then the cells' largest, x-major."""
        from geometry_service.lib import Grid, column_tops

        tops = column_tops(vertices, faces, Grid(self.bounds, self.grid_shape))
        return self._cells(np.where(np.isnan(tops), 0.0, np.minimum(tops, self.bounds[1, 2])))

    def _cells(self, z: np.ndarray) -> np.ndarray:
        """Column tops ``(nx, ny)`` -> the largest of each cell, never under the table top (0), ``(n * n,)``."""
        nx, ny, _ = self.grid_shape
        c = self.n
        z = np.maximum(z, 0.0)
        return z.reshape(c, nx // c, c, ny // c).max(axis=(1, 3)).reshape(-1).astype(np.float32)


class CAEEncoder(Encoder):
    """``cae<latent>``: the paper's convolutional autoencoder (:class:`simulation.state.cae.CAE`), ``latent`` 144
    or 256 values out, from a trained weights file (see :func:`simulation.state.cae.save_weights`).

    Loading checks the file's sha256 of the weights, that it holds a model of this latent size, and that it was
    trained on this grid (``grid_shape``, and ``grid_bounds`` when given: pass the scene's play volume).
    ``encode(sdf : (64, 64, 64)) -> (latent,)``, ``decode(z : (latent,)) -> (64, 64, 64)``, both in eval mode
    (batch norm from its running statistics) without gradients.
    """

    def __init__(self, latent: int, grid_shape: Sequence[int] = DEFAULT_GRID_SHAPE,
                 weights: Path | str | None = None,
                 grid_bounds: Sequence[Sequence[float]] | np.ndarray | None = None) -> None:
        self.name = f"cae{latent}"
        self.grid_shape = _grid_shape(grid_shape)
        if weights is None:
            weights = shipped_weights(latent)
        if weights is None:
            raise ValueError(
                f"{self.name}: no trained weights are shipped for it (none at {SHIPPED_WEIGHTS_DIR / self.name}.pt), "
                "so this encoder needs weights=<path> to a weights file: train one with `deepbuilder cae train` "
                "(simulation.state.cae.save_weights writes a state dict with its grid, latent size, data recipe, "
                "seed, metrics and sha256). The 'raw' and 'cp4' encoders (also 'cp1', 'cp12') work without weights.")
        from simulation.state import cae  # lazy: torch is loaded only by a worker with a CAE encoder

        self.weights = Path(weights)
        model, meta = cae.load_weights(self.weights, latent=latent, grid_shape=self.grid_shape,
                                       grid_bounds=grid_bounds)
        self._model: Autoencoder = model
        self._encode = cae.frozen_encoder(model)  # the same values, 1.5-2.5x faster at batch 1 (issue 34)
        self.metadata: CAEMetadata = meta
        self.latent = self.size = latent
        # the latent standardised by its training states' statistics, where the file holds them (issue 30)
        self._mean = None if meta.latent_mean is None else np.asarray(meta.latent_mean, dtype=np.float32)
        self._std = None if meta.latent_std is None else np.asarray(meta.latent_std, dtype=np.float32)
        logger.info("%s: loaded %s (sha256 %s, %s)", self.name, self.weights, meta.weights_sha256[:12],
                    meta.data_recipe)

    @property
    def truncation(self) -> float | None:
        """The SDF's clamp (m) the model was trained on and reconstructs, None for the whole SDF."""
        return self.metadata.truncation

    def parameters(self) -> dict[str, Any]:
        return {"latent": self.latent, "channels": list(self.metadata.channels), "arch": self.metadata.arch,
                "truncation": self.metadata.truncation, "standardised": self.standardised,
                "parameters": self._model.count_parameters(), "weights": str(self.weights),
                "grid_bounds": self.metadata.grid_bounds, "data_recipe": self.metadata.data_recipe,
                "seed": self.metadata.seed, "metrics": self.metadata.metrics}

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "weights_sha256": self.metadata.weights_sha256}

    @property
    def standardised(self) -> bool:
        """Whether the values out are the latent standardised, ``(z - latent_mean) / latent_std`` (the file's)."""
        return self._mean is not None and self._std is not None

    def encode(self, sdf: np.ndarray) -> np.ndarray:
        """``sdf : (64, 64, 64)`` -> ``(latent,)`` float32: the bottleneck, standardised where :attr:`standardised`."""
        z = self._encode(self._check_sdf(sdf))
        return z if self._mean is None or self._std is None else ((z - self._mean) / self._std).astype(np.float32)

    def decode(self, z: np.ndarray) -> np.ndarray:
        """``z : (latent,)`` (as :meth:`encode` gives it) -> ``(64, 64, 64)`` float32."""
        z = self._check_z(z)
        if self._mean is not None and self._std is not None:
            z = (z * self._std + self._mean).astype(np.float32)
        return self._model.decode_latent(z)


def shipped_weights(latent: int) -> Path | None:
    """The project's trained weights file of ``cae<latent>`` (:data:`SHIPPED_WEIGHTS_DIR`), or None if none ships."""
    path = SHIPPED_WEIGHTS_DIR / f"cae{latent}.pt"
    return path if path.is_file() else None


def make_encoder(name: str, grid_shape: Sequence[int] = DEFAULT_GRID_SHAPE, weights: Path | str | None = None, *,
                 grid_bounds: Sequence[Sequence[float]] | np.ndarray | None = None) -> Encoder:
    """The encoder called ``name`` (one of :data:`ENCODERS`) for SDFs of ``grid_shape``.

    ``weights`` is the trained weights file of a ``cae`` encoder (ignored by the others, with a warning);
    ``grid_bounds : (2, 3)`` the scene's grid bounds, which a ``cae`` encoder checks against its training grid.
    ValueError for an unknown name (listing the choices) and for bad arguments.
    """
    if name not in ENCODERS:
        raise ValueError(f"expected an encoder name out of {list(ENCODERS)}, got {name!r}")
    if weights is not None and not name.startswith("cae"):
        logger.warning("encoder %r takes no weights: ignoring %s", name, weights)
    if name == "raw":
        return RawEncoder(grid_shape)
    if name.startswith("cp") and name.endswith("t"):
        if grid_bounds is None:
            raise ValueError(f"{name}: expected grid_bounds (2, 3) (its truncation is {CP_TRUNCATION_VOXELS} voxels "
                             "of the grid), got None")
        return CPEncoder(int(name[2:-1]), grid_shape, truncation=cp_truncation(grid_shape, grid_bounds))
    if name.startswith("cp"):
        return CPEncoder(int(name[2:]), grid_shape)
    if name.startswith("heights"):
        return HeightsEncoder(int(name[7:]), grid_shape, grid_bounds)
    return CAEEncoder(int(name[3:]), grid_shape, weights, grid_bounds=grid_bounds)


def cp_truncation(grid_shape: Sequence[int], grid_bounds: Sequence[Sequence[float]] | np.ndarray) -> float:
    """The truncation (m) of a ``cp<rank>t`` encoder on a grid of ``grid_shape`` points (corners included) over
    ``grid_bounds : (2, 3)``: :data:`CP_TRUNCATION_VOXELS` of its largest voxel edge (24.8 mm on the printing
    scene's grid, the shipped CAE-144's truncation)."""
    b = np.asarray(grid_bounds, dtype=np.float64)
    shape = np.asarray(_grid_shape(grid_shape), dtype=np.float64)
    if b.shape != (2, 3) or not np.all(np.isfinite(b)) or not np.all(b[1] > b[0]):
        raise ValueError(f"expected grid_bounds (2, 3) finite, lower below upper, got {b.tolist()}")
    return float(CP_TRUNCATION_VOXELS * ((b[1] - b[0]) / (shape - 1)).max())


def from_wire(d: Mapping[str, Any], shape: Sequence[int] | None = None, encoder: str | None = None) -> np.ndarray:
    """An encoding back from its wire form (either form: ``float32`` values or ``float16`` base64) -> float32
    array of the wire's ``shape`` (``(size,)`` for the small encoders, ``grid_shape`` for ``raw``).

    ``shape`` and ``encoder``, when given, must match the wire's. ValueError (expected vs got) for anything else:
    a missing or wrong field, an unknown dtype, a bad shape, bad base64, a wrong number of values or bytes, values
    that are not finite numbers.
    """
    if not isinstance(d, Mapping):
        raise ValueError(f"expected a dict with 'encoder', 'shape', 'dtype' and the values, got {type(d).__name__}")
    name = d.get("encoder")
    if not isinstance(name, str):
        raise ValueError(f"expected 'encoder' as a string, got {name!r}")
    if encoder is not None and name != encoder:
        raise ValueError(f"expected encoder {encoder!r}, got {name!r}")
    raw_shape = d.get("shape")
    if (not isinstance(raw_shape, list | tuple) or not raw_shape
            or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in raw_shape)):
        raise ValueError(f"expected 'shape' as a list of positive integers, got {raw_shape!r}")
    got_shape = tuple(raw_shape)
    if shape is not None and got_shape != tuple(shape):
        raise ValueError(f"expected shape {list(shape)}, got {list(got_shape)}")
    n = math.prod(got_shape)
    if n > MAX_WIRE_VALUES:
        raise ValueError(f"expected at most {MAX_WIRE_VALUES} values, got shape {list(got_shape)} ({n} values)")
    dtype = d.get("dtype")
    if dtype == "float16":
        text = d.get("base64")
        if not isinstance(text, str):
            raise ValueError(f"expected 'base64' as a string for dtype float16, got {type(text).__name__}")
        try:
            data = base64.b64decode(text, validate=True)
        except (binascii.Error, ValueError) as exc:
            raise ValueError(f"expected valid base64 for dtype float16, got an invalid string ({exc})") from None
        if len(data) != 2 * n:
            raise ValueError(f"expected {2 * n} bytes ({n} float16 values of shape {list(got_shape)}), "
                             f"got {len(data)}")
        out = np.frombuffer(data, dtype="<f2").astype(np.float32)
    elif dtype == "float32":
        values = d.get("values")
        if not isinstance(values, list):
            raise ValueError(f"expected 'values' as a list for dtype float32, got {type(values).__name__}")
        if len(values) != n:
            raise ValueError(f"expected {n} values (shape {list(got_shape)}), got {len(values)}")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            bad = next(v for v in values if not isinstance(v, int | float) or isinstance(v, bool))
            raise ValueError(f"expected numbers in 'values', got {bad!r}")
        out = np.asarray(values, dtype=np.float64).astype(np.float32)
    else:
        raise ValueError(f"expected dtype 'float16' or 'float32', got {dtype!r}")
    if not np.isfinite(out).all():
        raise ValueError(f"expected finite values, got {int((~np.isfinite(out)).sum())} NaN or infinite")
    return out.reshape(got_shape)


def _grid_shape(shape: Sequence[int]) -> tuple[int, int, int]:
    s = tuple(shape)
    if len(s) != 3 or not all(isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 2 for n in s):
        raise ValueError(f"expected a grid shape of 3 sizes >= 2, got {list(s)}")
    return int(s[0]), int(s[1]), int(s[2])
