"""Soft-body deformation of printed segments (case study B): shape-matched particle clusters.

The paper let printed segments deform in NVIDIA Flex, a position-based-dynamics (PBD) engine: each segment's
particles were grouped by a shape-matching constraint, and a new segment's constraint took in the particles of
the structure where it intersects it, "effectively connecting the two segments by an elastic link"; a fixed
number of damped iterations after each attach; stiffness and damping tuned by eye to behave like NinjaFlex
(footnote 18: speed, not physical accuracy, was the aim). This module is that model without Flex.

* A body is a set of particles (``points : (n, 3)``, metres; sample them with :func:`particles_in_box` or
  :func:`particles_in_solid`, at least 8 each). :meth:`ClusterSystem.add_fixed` adds particles that never move
  (the initial blocks, the table); :meth:`ClusterSystem.add_segment` adds a printed segment: free particles and
  one shape-matched cluster (Mueller et al. 2005, "Meshless deformations based on shape matching").
* Links: a cluster's members are its own particles (weight 1) and every particle of an earlier body within
  ``link_distance`` of one of them (weight ``Material.link_weight``, ``Material.anchor_weight`` if fixed). The
  rigid fit is taken over all members; the goals pull free neighbours too (by ``Material.link_pull`` of their
  correction), so that a segment hanging off another one is carried by it; fixed ones never move, which anchors
  what is printed on a block. Links are made once, when the segment is added (what is printed later links to
  it, not the reverse, as in the paper); a cluster's rest shape is where its members were then, so a segment
  printed onto a sagged structure is at rest as printed. ``link_distance`` is a physical depth: the bond's
  stiffness grows with the number of neighbours it takes in, about independent of the particle spacing while
  the spacing is below it (at one spacing, segments on a thin overlap found no neighbours: take 1.5 spacings or
  more; 10 mm spacing with the 15 mm default is what the presets were tuned on). Optional ``probes`` on the
  segment's surface (:func:`surface_probes`) link what lies within ``probe_distance`` of its surface too: a
  segment whose particles lie deep inside it (a sliver of a candidate sunk mostly into what it prints on) touches
  its support although no particle pair is within ``link_distance`` (found in case B: such a sliver linked to
  nothing and fell through the table).
* Weak bonds are reinforced (``Material.min_bond``): a segment on a small contact patch would otherwise swing
  about it like a pendulum for hundreds of iterations (the fit follows a rotation about a nearly point-like set
  of neighbours), never resting within the budget; its neighbours' weights are raised until the fit takes back
  at least ``min_bond`` of any small swing or shift per iteration (:class:`shape_matching.Bond`). Bonds already
  that firm (most) are untouched. Without it, in six random 30-segment stacks, 1 to 13 settles of 30 did not
  rest and segments moved up to 14 cm; with 0.15 every settle rested, within 32 iterations, and no segment
  moved more than 9 mm (bench/printing_deformation.py). The price: no contact, however small, holds less
  firmly than the floor.
* No contacts: bodies touch only through their links. A segment linked to nothing falls freely (damped: its
  speed tends to g time_step / damping, 0.41 m/s) for as long as it is settled, and never rests.
* :meth:`ClusterSystem.settle`: a fixed number of PBD iterations (``iterations``, 50 by default) under
  gravity with damping, Gauss-Seidel over the clusters in the order added (supports before what they carry:
  a chain of segments follows its support in one sweep; Jacobi averaging, tried first, left most settles of a
  random stack still moving after 50 iterations); it
  reports whether the largest particle speed ended below ``Material.rest_speed``. The iteration is in
  :mod:`shape_matching` (numpy, the reference) and ``_native/shape_matching.c`` (C, built on first use; numpy
  without a compiler); they agree to ~1e-15 m. No randomness: the same inputs give the same positions, bit for
  bit, on one machine and path. The ``rigid`` preset skips the solve: nothing moves, every displacement is 0.
* Results per segment: :meth:`ClusterSystem.transform`, the best-fit rigid transform of its own particles from
  rest to now (to move its mesh), and :meth:`ClusterSystem.displacement`, the distance its centre moved and the
  angle of its rotation (the paper's per-segment displacement "both in Cartesian and quaternion space").

Units are SI; gravity is -z.
"""

from __future__ import annotations

import bisect
import itertools
import logging
import math
from dataclasses import dataclass, field

import manifold3d as m3d
import numpy as np
from scipy.spatial import cKDTree

from geometry_service.lib.candidate import matrix_to_quat
from geometry_service.lib.mesh import from_manifold
from simulation.sim.shape_matching import Bond, Packed, run

logger = logging.getLogger(__name__)

#: the samplers give at least this many particles per body (halving the spacing until they do)
MIN_PARTICLES = 8
#: a neighbour counts as within ``link_distance`` up to this much beyond it (m), so that grid points exactly one
#: spacing apart link despite rounding
LINK_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Material:
    """Settings of the cluster model. An iteration is one PBD step of ``time_step`` seconds.

    stiffness: the fraction of the way to its goal a particle moves per iteration (Mueller 2005's alpha, in
        (0, 1]); alpha < 1 acts like a spring of k/m = alpha / time_step^2 inside each segment (a particle's own
        static sag g time_step^2 (1 - alpha) / alpha); 1 projects every cluster onto its fit each iteration, so
        that only the links give.
    damping: the fraction of every particle's velocity removed per iteration, in [0, 1) (a drag of
        damping / time_step per second); 0.3 came to rest fastest (0.12 to 0.35 tried).
    link_weight: the weight in a cluster's fit of a particle of another segment, relative to its own (1).
    link_pull: the fraction of its correction towards the new cluster's goal such a neighbour takes, in [0, 1]:
        how the structure carries the new segment. Weakly, with heavy neighbours: a second cube on the end of the
        cantilever below raises the first one's sag by 12 % (pulls of 3 and 10, tried, carried more but did not rest).
    anchor_weight: the weight of a fixed particle (block, table) in a cluster's fit; fixed particles never move.
    time_step: seconds per iteration: gravity moves a free particle by g time_step^2 per iteration, so the sag
        scales with time_step^2 at the same iteration count (1/80 s: 1.5 mm).
    min_bond: the least fraction of a small swing or shift of a segment on its neighbours that one iteration
        takes back (neighbour weights are raised to it; 0: off). Bounds the softest bond, and so the iterations to
        rest; see the module docstring.
    rest_speed: at rest when no particle is faster (m/s): 1 mm/s is 12.5 um per iteration at 1/80 s; and not
        creeping (``REST_DECAY``: slow but not slowing down is not at rest).
    rigid: skip the solve: nothing ever moves (every displacement is exactly 0).

    The defaults are ``ninjaflex``'s. Not calibrated against a modulus, and it cannot be: a 9 x 9 cm NinjaFlex
    cantilever sags 3.3-4.2 mm here for any overhang of 9-45 cm, linearly in gravity, where beam theory (and the FE
    of :mod:`geometry_service.lib.fe`, within 2 % of it) gives 26 um to 7.7 mm: the sag measures the compliance of
    the links, not of the material, so no stiffness or time step matches both ends. The model is qualitative, tuned
    as the paper's was to sag visibly (millimetres); the structural measures are the scene's ``fe_analysis``.
    """

    name: str
    stiffness: float = 1.0
    damping: float = 0.3
    link_weight: float = 20.0
    link_pull: float = 1.0
    anchor_weight: float = 20.0
    time_step: float = 1.0 / 80.0
    gravity: float = 9.81
    min_bond: float = 0.15
    rest_speed: float = 1e-3
    rigid: bool = False

    def __post_init__(self) -> None:
        checks = [("stiffness", self.stiffness, 0.0 < self.stiffness <= 1.0, "in (0, 1]"),
                  ("damping", self.damping, 0.0 <= self.damping < 1.0, "in [0, 1)"),
                  ("link_weight", self.link_weight, self.link_weight >= 0.0, ">= 0"),
                  ("link_pull", self.link_pull, 0.0 <= self.link_pull <= 1.0, "in [0, 1]"),
                  ("anchor_weight", self.anchor_weight, self.anchor_weight >= 0.0, ">= 0"),
                  ("time_step", self.time_step, self.time_step > 0.0, "> 0"),
                  ("gravity", self.gravity, self.gravity >= 0.0, ">= 0"),
                  ("min_bond", self.min_bond, 0.0 <= self.min_bond < 1.0, "in [0, 1)"),
                  ("rest_speed", self.rest_speed, self.rest_speed > 0.0, "> 0")]
        for what, value, ok, expected in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and ok):
                raise ValueError(f"Material {self.name!r}: expected {what} {expected}, got {value!r}")


#: presets. ``ninjaflex``, 10 mm spacing, 15 mm links: a 90 mm cube cantilevered half off a 90 mm block sags
#: 3.9 mm at its centre (4.9 mm at the free edge, 3.7 deg) and rests after 20 iterations; fully supported, 0.7 mm;
#: random 30-segment stacks rest within 32 of the 50 iterations after every attach. ``pla``: a stiff
#: thermoplastic for comparison (the cantilever: 0.06 mm). ``rigid``: nothing moves (no solve).
#: bench/printing_deformation.py prints these figures; tests/sim/test_deformation.py holds them to bounds.
MATERIALS: dict[str, Material] = {
    "rigid": Material("rigid", rigid=True),
    "ninjaflex": Material("ninjaflex"),
    "pla": Material("pla", link_weight=100.0, anchor_weight=100.0, time_step=1.0 / 240.0, min_bond=0.5),
}


#: a settle whose last speed is below ``Material.rest_speed`` rests only if it is also still (below this share of
#: it) or slowing down (the last speed at most ``REST_DECAY`` of the speed ``REST_WINDOW`` iterations before): a cube
#: held by 5 links crept at a constant 0.65-0.74 mm/s, 0.25 mm per settle, 7.8 mm over 30 settles, each flagged at
#: rest under the 1 mm/s threshold alone (issue 31; tests/sim/test_deformation.py)
REST_STILL = 0.01
REST_DECAY = 0.5
REST_WINDOW = 10


def _creeping(speeds: np.ndarray, rest_speed: float) -> bool:
    """Whether the largest particle speeds ``speeds : (iterations,)`` (m/s) end below ``rest_speed`` without being
    still or slowing down (see ``REST_DECAY``)."""
    last = float(speeds[-1])
    if last < REST_STILL * rest_speed or len(speeds) < 2:
        return False
    earlier = float(speeds[max(0, len(speeds) - 1 - REST_WINDOW)])
    return last > REST_DECAY * earlier


@dataclass(frozen=True)
class SettleResult:
    """What :meth:`ClusterSystem.settle` did.

    iterations: iterations run; rested: the last one's largest speed was below ``Material.rest_speed``;
    max_speed: that speed (m/s); rest_iteration: the iteration (1-based) from which every speed stayed below
    ``rest_speed`` (0 when none ran), None if not rested; speeds : (iterations,) the largest particle speed of
    each iteration; native: the C kernel ran (else numpy, or nothing for a rigid material).
    """

    iterations: int
    rested: bool
    max_speed: float
    rest_iteration: int | None
    speeds: np.ndarray = field(repr=False)
    native: bool = False


@dataclass(frozen=True)
class _Body:
    fixed: bool
    start: int
    stop: int
    links: int = 0


def _points(points: object, what: str = "points") -> np.ndarray:
    try:
        arr = np.array(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"expected {what} : (n, 3) floats, got {type(points).__name__} ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 1:
        raise ValueError(f"expected {what} : (n, 3) floats with n >= 1, got an array of shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(arr), axis=1)))
        raise ValueError(f"expected {what} : (n, 3) finite floats, got {bad} rows with NaN or inf")
    return arr


def _positive(value: float, what: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"expected {what} > 0 (m), got {value!r}")
    return v


def _grid(lo: np.ndarray, extent: np.ndarray, spacing: float, minimum: int) -> tuple[np.ndarray, ...]:
    """Cell centres along each axis: ceil(extent / spacing) cells (at least ``minimum``) filling the extent."""
    counts = [max(minimum, math.ceil(e / spacing - 1e-9)) for e in extent]
    return tuple(lo[i] + (np.arange(n) + 0.5) * extent[i] / n for i, n in enumerate(counts))


def particles_in_box(size: object, frame: object, spacing: float) -> np.ndarray:
    """Particles (n, 3) on the cell centres of a regular grid filling a cuboid ``size : (3,)`` centred at the
    origin of ``frame : (4, 4)`` (box to world), at most ``spacing`` apart; at least 2 per axis (8 in all)."""
    s = np.asarray(size, dtype=np.float64)
    t = np.asarray(frame, dtype=np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"expected size : (3,) positive finite floats, got {np.asarray(size)!r}")
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"expected frame : (4, 4) finite floats, got an array of shape {t.shape}")
    axes = _grid(-s / 2, s, _positive(spacing, "spacing"), 2)
    local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return local @ t[:3, :3].T + t[:3, 3]


def _inside_grid(solid: m3d.Manifold, lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """The cell centres of the grid over ``lo..hi`` that lie inside ``solid`` (n, 3): per column one ray cast down,
    a point inside where the winding of the hits above it is positive. In Python floats per column (a column has a
    few hits: numpy's per-call overhead was most of the time, issue 34), the same points as the vectorised form."""
    xs, ys, zs = _grid(lo, hi - lo, spacing, 1)
    neg_z = (-zs).tolist()
    zl = zs.tolist()
    top, bottom = float(hi[2] + 1.0), float(lo[2] - 1.0)
    out: list[tuple[float, float, float]] = []
    for x in xs.tolist():
        for y in ys.tolist():
            hits = solid.ray_cast((x, y, top), (x, y, bottom))
            if not hits:
                continue
            # winding along the downward ray: +1 entering (normal up), -1 leaving; inside where the sum above > 0
            down = sorted(((-h.position[2], _sign(h.normal[2])) for h in hits), key=lambda hit: hit[0])
            neg_hz = [d for d, _ in down]  # ascending: the hits from the top down
            wind = list(itertools.accumulate(w for _, w in down))
            for k, nz in enumerate(neg_z):
                above = bisect.bisect_left(neg_hz, nz)  # hits strictly above z
                if above > 0 and wind[above - 1] > 0:
                    out.append((x, y, zl[k]))
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def _sign(v: float) -> float:
    """``np.sign`` of a float."""
    return 1.0 if v > 0 else -1.0 if v < 0 else 0.0 if v == 0 else math.nan


def particles_in_solid(solid: m3d.Manifold, spacing: float) -> np.ndarray:
    """Particles (n, 3) on the cell centres of a regular axis-aligned grid over the bounding box of ``solid``
    that lie inside it (winding of manifold3d ray casts along -z), at most ``spacing`` apart; the spacing is
    halved until there are at least 8 (for a cuboid aligned with the axes, the points of :func:`particles_in_box`)."""
    h = _positive(spacing, "spacing")
    if not isinstance(solid, m3d.Manifold) or solid.is_empty():
        raise ValueError(f"expected a non-empty manifold3d.Manifold, got {type(solid).__name__}"
                         + (" (empty)" if isinstance(solid, m3d.Manifold) else ""))
    lo, hi = (np.asarray(b, dtype=np.float64) for b in np.asarray(solid.bounding_box()).reshape(2, 3))
    for _ in range(8):
        pts = _inside_grid(solid, lo, hi, h)
        if len(pts) >= MIN_PARTICLES:
            return pts
        h /= 2.0
    raise ValueError(f"expected a solid thick enough for {MIN_PARTICLES} particles at spacing {spacing!r} / 128, "
                     f"got {len(pts)} (volume {solid.volume():.3g} m^3)")


def surface_probes(solid: m3d.Manifold, spacing: float) -> np.ndarray:
    """Points (k, 3) on the surface of ``solid``: its vertices and a barycentric grid on each triangle, at most
    ``spacing`` apart along every edge (every surface point lies within ``spacing`` of one)."""
    h = _positive(spacing, "spacing")
    if not isinstance(solid, m3d.Manifold) or solid.is_empty():
        raise ValueError(f"expected a non-empty manifold3d.Manifold, got {type(solid).__name__}"
                         + (" (empty)" if isinstance(solid, m3d.Manifold) else ""))
    v, f = from_manifold(solid)
    tri = v[f]
    out = [v]
    # each triangle's longest edge in steps of at most h (a triangle no longer than h: its vertices suffice)
    steps = np.ceil(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1) / h - 1e-9).astype(np.int64)
    for n in np.unique(steps[steps >= 2]):
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = i + j <= n
        bary = np.stack([i[keep], j[keep], n - i[keep] - j[keep]], axis=1) / n  # (m, 3)
        out.append(np.einsum("mk,tkd->tmd", bary, tri[steps == n]).reshape(-1, 3))
    return np.concatenate(out)


class ClusterSystem:
    """Fixed bodies and shape-matched segment clusters (module docstring); ``iterations`` per :meth:`settle`.

    ``native``: use the C kernel when it builds (else numpy; False: always numpy, the reference)."""

    def __init__(self, material: Material, iterations: int = 50, native: bool = True) -> None:
        if not isinstance(material, Material):
            raise ValueError(f"expected a Material, got {type(material).__name__}")
        if int(iterations) != iterations or iterations < 0:
            raise ValueError(f"expected iterations : int >= 0, got {iterations!r}")
        self.material = material
        self.iterations = int(iterations)
        self.native = native
        self._bodies: list[_Body] = []
        self._rest = np.zeros((0, 3))
        self._clusters: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []  # idx, w, share, q
        self._s = Packed(x=np.zeros((0, 3)), v=np.zeros((0, 3)), free=np.zeros(0), off=np.zeros(1, dtype=np.int64),
                         idx=np.zeros(0, dtype=np.int64), w=np.zeros(0), share=np.zeros(0),
                         q=np.zeros((0, 3)), inv_inertia=np.zeros(0), quat=np.zeros((0, 4)))

    # ---------------------------------------------------------------- building
    def _append(self, pts: np.ndarray, fixed: bool, links: int = 0) -> int:
        start = len(self._rest)
        self._bodies.append(_Body(fixed, start, start + len(pts), links))
        self._rest = np.concatenate([self._rest, pts])
        s = self._s
        s.x = np.concatenate([s.x, pts])
        s.v = np.concatenate([s.v, np.zeros_like(pts)])
        s.free = np.concatenate([s.free, np.full(len(pts), 0.0 if fixed else 1.0)])
        return len(self._bodies) - 1

    def add_fixed(self, points: object) -> int:
        """Add particles ``points : (n, 3)`` that never move (a block, the table); returns the body id."""
        body = self._append(_points(points), fixed=True)
        self._pack()
        return body

    def add_segment(self, points: object, link_distance: float = 0.015, probes: object = None,
                    probe_distance: float | None = None) -> int:
        """Add a printed segment of free particles ``points : (n, 3)`` as a new cluster, linked to every particle
        of the bodies already added within ``link_distance`` (m) of one of its own, and within ``probe_distance``
        (m; default ``link_distance``) of one of ``probes : (k, 3)`` (points of the segment's surface, see
        :func:`surface_probes`: they find its contact where its particles lie too far inside, as on a thin
        addition); returns the body id."""
        pts = _points(points)
        reach = float(link_distance)
        if not (math.isfinite(reach) and reach >= 0.0):
            raise ValueError(f"expected link_distance >= 0 (m), got {link_distance!r}")
        probe_pts = None if probes is None else _points(probes, "probes")
        probe_reach = reach if probe_distance is None else float(probe_distance)
        if not (math.isfinite(probe_reach) and probe_reach >= 0.0):
            raise ValueError(f"expected probe_distance >= 0 (m), got {probe_distance!r}")
        near = np.zeros(0, dtype=np.int64)
        if len(self._rest):
            near = self._near_points(pts, reach + LINK_TOLERANCE)
            if probe_pts is not None:
                near = np.union1d(near, self._near_probes(probe_pts, probe_reach))
        start = len(self._rest)
        body = self._append(pts, fixed=False, links=len(near))
        idx = np.concatenate([np.arange(start, start + len(pts), dtype=np.int64), near])
        m = self.material
        free = self._s.free[near] > 0
        w_links = np.where(free, m.link_weight, m.anchor_weight)
        if len(near) and m.min_bond > 0:
            w_links = w_links * Bond(pts, self._s.x[near], w_links).scale_for(m.min_bond)
        w = np.concatenate([np.ones(len(pts)), w_links])
        share = np.concatenate([np.ones(len(pts)), np.where(free, m.link_pull, 0.0)])
        rest = self._s.x[idx]
        q = rest - (w @ rest) / w.sum()
        self._clusters.append((idx, w, share, q))
        self._s.quat = np.concatenate([self._s.quat, [[0.0, 0.0, 0.0, 1.0]]])
        if not len(near):
            logger.info("segment %d links to nothing: it will fall", body)
        self._pack()
        return body

    def _near_points(self, pts: np.ndarray, r: float) -> np.ndarray:
        """Indices (ascending) of the particles within ``r`` (m) of one of ``pts : (n, 3)``: a tree over the particles
        in the points' box grown by twice ``r`` only (the others lie farther in one coordinate), the same pairs
        tested, so the same set as over all particles (issue 34: the tree over all of them was most of the time)."""
        x = self._s.x
        lo, hi = pts.min(axis=0) - 2.0 * r, pts.max(axis=0) + 2.0 * r
        box = np.flatnonzero(np.all((x >= lo) & (x <= hi), axis=1))
        if not len(box):
            return box
        found = cKDTree(x[box]).query_ball_point(pts, r=r)
        return box[np.unique(np.concatenate([np.asarray(f, dtype=np.int64) for f in found]))]

    def _near_probes(self, probes: np.ndarray, reach: float) -> np.ndarray:
        """Indices of the particles within ``reach`` (m) of one of ``probes : (k, 3)``."""
        lo, hi = probes.min(axis=0) - reach, probes.max(axis=0) + reach
        box = np.flatnonzero(np.all((self._s.x >= lo) & (self._s.x <= hi), axis=1))
        if not len(box):
            return box
        x, r = self._s.x[box], reach + LINK_TOLERANCE
        # a tree over the probes near those particles only (the others lie farther than r from every one in one
        # coordinate), the same pairs tested: a few hundred probes instead of all of them (issue 34)
        near = np.all((probes >= x.min(axis=0) - 2.0 * r) & (probes <= x.max(axis=0) + 2.0 * r), axis=1)
        if not near.any():
            return box[:0]
        d, _ = cKDTree(probes[near]).query(x, distance_upper_bound=r)
        return box[np.isfinite(d)]

    def _pack(self) -> None:
        s = self._s
        k = len(self._clusters)
        counts = [len(c[0]) for c in self._clusters]
        s.off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        s.idx = np.concatenate([c[0] for c in self._clusters]) if k else np.zeros(0, dtype=np.int64)
        s.w = np.concatenate([c[1] for c in self._clusters]) if k else np.zeros(0)
        s.share = np.concatenate([c[2] for c in self._clusters]) if k else np.zeros(0)
        s.q = np.concatenate([c[3] for c in self._clusters]) if k else np.zeros((0, 3))
        inertia = np.array([c[1] @ np.einsum("mi,mi->m", c[3], c[3]) for c in self._clusters])
        s.inv_inertia = np.where(inertia > 0, 1.0 / np.where(inertia > 0, inertia, 1.0), 0.0) if k else np.zeros(0)

    # ---------------------------------------------------------------- solving
    def settle(self, iterations: int | None = None) -> SettleResult:
        """Run ``iterations`` (default: the system's) damped iterations under gravity; see :class:`SettleResult`.
        A rigid material runs none: nothing moves."""
        n = self.iterations if iterations is None else int(iterations)
        if n < 0:
            raise ValueError(f"expected iterations >= 0, got {iterations!r}")
        m = self.material
        if m.rigid or n == 0 or not self._clusters:
            return SettleResult(0, True, 0.0, 0, np.zeros(0))
        gravity = np.array([0.0, 0.0, -m.gravity])
        speeds, used_c = run(self._s, n, m.time_step, gravity, m.stiffness, m.damping, self.native)
        slow = speeds < m.rest_speed
        moving = np.flatnonzero(~slow)
        rest_at = None if len(moving) and moving[-1] == n - 1 else (int(moving[-1]) + 2 if len(moving) else 1)
        if rest_at is not None and _creeping(speeds, m.rest_speed):
            rest_at = None  # slow but not slowing down: it keeps moving, settle after settle
        return SettleResult(n, rest_at is not None, float(speeds[-1]), rest_at, speeds, used_c)

    # ---------------------------------------------------------------- results
    def _body(self, body_id: int) -> _Body:
        ok = isinstance(body_id, int | np.integer) and not isinstance(body_id, bool)
        if not (ok and 0 <= body_id < len(self._bodies)):
            raise ValueError(f"expected a body id in [0, {len(self._bodies)}), got {body_id!r}")
        return self._bodies[int(body_id)]

    def _fit(self, body: _Body) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best rigid fit (rotation (3, 3), rest centre (3,), centre now (3,)) of a body's own particles."""
        rest, now = self._rest[body.start:body.stop], self._s.x[body.start:body.stop]
        c0, c = rest.mean(axis=0), now.mean(axis=0)
        u, _, vt = np.linalg.svd((now - c).T @ (rest - c0))
        fix = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(u @ vt))) or 1.0])
        return u @ fix @ vt, c0, c

    def transform(self, body_id: int) -> np.ndarray:
        """(4, 4) best-fit rigid transform (least squares) of the body's particles from rest to now; identity
        for fixed bodies."""
        return self.motion(body_id)[2]

    def displacement(self, body_id: int) -> tuple[float, float]:
        """Distance (m) the body's centre moved since it was added, and the angle (rad) of its rotation."""
        d, angle, _ = self.motion(body_id)
        return d, angle

    def motion(self, body_id: int) -> tuple[float, float, np.ndarray]:
        """:meth:`displacement` and :meth:`transform` from one fit (the same values as the two calls)."""
        body = self._body(body_id)
        t = np.eye(4)
        if body.fixed:
            return 0.0, 0.0, t
        r, c0, c = self._fit(body)
        t[:3, :3], t[:3, 3] = r, c - r @ c0
        q = matrix_to_quat(r)
        return float(np.linalg.norm(c - c0)), float(2.0 * math.atan2(np.linalg.norm(q[:3]), abs(q[3]))), t

    def displacements(self) -> tuple[np.ndarray, np.ndarray]:
        """Arrays (k,) of :meth:`displacement` (metres, radians) of every segment, in the order they were added."""
        pairs = [self.displacement(i) for i, b in enumerate(self._bodies) if not b.fixed]
        arr = np.array(pairs, dtype=np.float64).reshape(-1, 2)
        return arr[:, 0].copy(), arr[:, 1].copy()

    def links(self, body_id: int) -> int:
        """How many particles of other bodies the segment's cluster took in (0: unsupported, it falls)."""
        return self._body(body_id).links

    @property
    def bodies(self) -> int:
        return len(self._bodies)

    @property
    def positions(self) -> np.ndarray:
        """(N, 3) every particle now, in the order added (a copy)."""
        return self._s.x.copy()

    @property
    def rest_positions(self) -> np.ndarray:
        """(N, 3) every particle where it was added (a copy)."""
        return self._rest.copy()
