"""The structure a printing episode grows: initial blocks, printed segments, the table as support, deformation.

The solid is a manifold3d object (no meshes on the way between printability, union and measures). Its parts:

* initial blocks: seeded cuboids standing on the table (z = 0) inside the block region, never overlapping
  (their circumscribed circles are kept apart), fixed in the deformation;
* printed segments: what :meth:`geometry_service.lib.printability.Printability.addition_world` adds (the segment
  with its 1 mm embedding), clipped to z >= 0 so that nothing reaches into the table; each is one shape-matched
  particle cluster (:mod:`simulation.sim.deformation`), linked to the particles near its own and near its surface
  (probes half a spacing apart, reaching ``link_distance`` less half a spacing, at least a spacing: as deep as a
  particle half a spacing inside would, so that a printed segment always links to what it stands on);
* the table: with ``seed_on_table`` (the paper's permission to seed) a slab under the play field is part of the
  *support* (what a candidate is evaluated against) and fixed particles under a segment printed on it, never part
  of the *structure* (what is measured, observed and collides as the state).

After each attach the clusters settle; a segment whose cluster moved (> 0.1 mm or 0.1 mrad) is moved rigidly by
its cluster's best-fit transform and the solid is rebuilt from its parts: the state mesh follows the clusters, to
0.1 mm (a segment moves again when that would move one of its vertices more than 0.1 mm, so the settle's micrometres
leave the mesh as it was: issue 34's SDF updates only where the mesh changed).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass, field

import manifold3d as m3d
import numpy as np

from geometry_service.lib import Printability, StateMeasures, ToolPath, closest_point, measure_state
from geometry_service.lib.mesh import box, from_manifold
from simulation.sim.deformation import (
    MATERIALS,
    ClusterSystem,
    Material,
    particles_in_box,
    particles_in_solid,
    surface_probes,
)
from simulation.worker.scenes.printing_spec import PrintingConfig

log = logging.getLogger(__name__)

#: a cluster that moved less than this (m, rad) leaves its segment where it was printed; a segment moves again only
#: when its cluster would move a vertex more than this (m) from where it is
MOVED_TOL = 1e-4
SLAB_DEPTH = 0.05


@dataclass
class Segment:
    """One printed segment: its solid as printed (world), the solid now (after deformation), its candidate's
    layer frame ``(4, 4)``, size ``(3,)`` and the cluster id."""

    rest: m3d.Manifold
    now: m3d.Manifold
    layer_frame: np.ndarray
    size: np.ndarray
    cluster: int
    toolpath: ToolPath | None = None
    displacement: float = 0.0
    angle: float = 0.0
    #: the transform ``(4, 4)`` from rest that ``now`` was made with (identity: ``now`` is ``rest``)
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class Block:
    size: tuple[float, float, float]
    frame: np.ndarray  # (4, 4)


@dataclass
class Structure:
    """Blocks, segments and the deformation system; ``solid`` is the structure now (possibly empty)."""

    blocks: list[Block]
    material: Material
    spacing: float
    link_distance: float
    seed_on_table: bool
    slab: m3d.Manifold
    system: ClusterSystem
    segments: list[Segment] = field(default_factory=list)
    solid: m3d.Manifold = field(default_factory=m3d.Manifold)
    _support: tuple[m3d.Manifold, m3d.Manifold] | None = None

    @classmethod
    def start(cls, rng: np.random.Generator, cfg: PrintingConfig) -> Structure:
        """Seeded initial blocks (see the module doc) for a ``PrintingConfig`` ``cfg``."""
        lo, hi = cfg.initial_blocks
        count = int(rng.integers(lo, hi + 1))
        bx, by, bz = (float(v) for v in cfg.block_size)
        size = (bx, by, bz)
        radius = 0.5 * math.hypot(size[0], size[1])
        (fx, fy), (rx, ry) = cfg.field_center, cfg.block_region
        centres: list[np.ndarray] = []
        blocks: list[Block] = []
        placed = [(x, y, math.radians(yaw)) for x, y, yaw in cfg.block_positions or ()]
        if cfg.block_positions is not None:
            count = len(placed)
        for _ in range(200 * max(1, count)):
            if len(blocks) == count:
                break
            if placed:  # given, not drawn (the config checked them)
                x, y, yaw = placed[len(blocks)]
                blocks.append(_standing(size, x, y, yaw))
                continue
            xy = np.array([fx, fy]) + rng.uniform(-0.5, 0.5, 2) * (np.array([rx, ry]) - 2 * radius).clip(0.0)
            yaw = float(rng.uniform(-math.pi, math.pi))
            if any(np.linalg.norm(xy - o) < 2 * radius for o in centres):
                continue
            centres.append(xy)
            blocks.append(_standing(size, float(xy[0]), float(xy[1]), yaw))
        if len(blocks) < count:
            log.warning("placed %d of %d initial blocks: the block region is too small", len(blocks), count)
        overrides = {k: getattr(cfg, k) for k in ("stiffness", "damping") if getattr(cfg, k) is not None}
        material = dataclasses.replace(MATERIALS[cfg.material], **overrides)
        system = ClusterSystem(material, iterations=cfg.deformation_iterations)
        for b in blocks:
            system.add_fixed(particles_in_box(np.asarray(b.size), b.frame, cfg.particle_spacing))
        sx, sy = cfg.field_size
        slab_frame = np.eye(4)
        slab_frame[:3, 3] = [fx, fy, -SLAB_DEPTH / 2]
        slab = box((sx + 0.4, sy + 0.4, SLAB_DEPTH), slab_frame)
        out = cls(blocks, material, cfg.particle_spacing, cfg.link_distance, cfg.seed_on_table,
                  slab, system)
        out.solid = out._rebuild()
        return out

    # -- geometry -----------------------------------------------------------------------------------------
    def _rebuild(self) -> m3d.Manifold:
        parts = [box(b.size, b.frame) for b in self.blocks] + [s.now for s in self.segments]
        if not parts:
            return m3d.Manifold()
        return m3d.Manifold.batch_boolean(parts, m3d.OpType.Add) if len(parts) > 1 else parts[0]

    @property
    def empty(self) -> bool:
        return self.solid.is_empty()

    def support(self) -> m3d.Manifold:
        """What a candidate prints on: the structure, and the table slab with ``seed_on_table`` (the union is kept
        while the structure stays the same object: acts that print nothing reuse it, and manifold3d its collider)."""
        if not self.seed_on_table:
            return self.solid
        cached = self._support
        if cached is not None and cached[0] is self.solid:
            return cached[1]
        out = self.slab if self.empty else self.solid + self.slab
        self._support = (self.solid, out)
        return out

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """``vertices : (n, 3)``, ``faces : (m, 3)`` of the structure (empty arrays when there is none)."""
        if self.empty:
            return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
        return from_manifold(self.solid)

    # -- printing -----------------------------------------------------------------------------------------
    def add(self, result: Printability, toolpath: ToolPath | None) -> dict[str, float]:
        """Unite a printable ``result``'s segment, attach its cluster, settle; the deformation figures."""
        addition = result.addition_world()
        assert result.printable and addition is not None
        added = addition ^ _ABOVE_TABLE
        if added.is_empty():
            added = addition
        lo, hi = np.asarray(added.bounding_box()).reshape(2, 3)
        pts = particles_in_solid(added, self.spacing)
        if self.seed_on_table and lo[2] <= 2e-3:  # printed on the table: fixed table particles under it
            under = np.eye(4)
            under[:3, 3] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, -self.spacing / 2]
            self.system.add_fixed(particles_in_box(np.array([hi[0] - lo[0], hi[1] - lo[1], self.spacing]), under,
                                                   self.spacing))
        # probes on its surface find the contact where its particles lie too deep (a sliver of a candidate mostly
        # inside the structure): reaching as deep as a particle half a spacing inside would, so no farther sideways
        cid = self.system.add_segment(pts, link_distance=self.link_distance,
                                      probes=surface_probes(added, self.spacing / 2),
                                      probe_distance=max(self.link_distance - self.spacing / 2, self.spacing))
        if not self.system.links(cid):
            log.warning("printed segment %d links to nothing: it will fall", len(self.segments))
        self.segments.append(Segment(added, added, result.candidate.layer_frame.copy(),
                                     np.asarray(result.candidate.size, float), cid, toolpath))
        settle = self.system.settle()
        moved = False
        for s in self.segments:
            d, ang, fit = self.system.motion(s.cluster)
            s.displacement, s.angle = float(d), float(ang)
            t = fit if d > MOVED_TOL or ang > MOVED_TOL else np.eye(4)
            # moved again only once the cluster would move its vertices more than MOVED_TOL from where they are:
            # the settle moves most segments by micrometres with every print, which left no triangle of the state
            # mesh the same from one print to the next (so no SDF could be updated where it changed, issue 34)
            if _vertex_move(s.rest, s.pose, t) > MOVED_TOL:
                s.now = s.rest if np.array_equal(t, np.eye(4)) else s.rest.transform(np.asarray(t)[:3, :4])
                s.pose = t
                moved = True
        self.solid = self._rebuild() if moved else (self.solid + added if not self.empty else added)
        disp = np.array([s.displacement for s in self.segments])
        return {"displacement_mean": float(disp.mean()), "displacement_max": float(disp.max()),
                "displacement_angle_max": float(max(s.angle for s in self.segments)),
                "deformation_iterations": float(settle.iterations), "deformation_rested": float(settle.rested)}

    # -- measures -----------------------------------------------------------------------------------------
    def measures(self) -> StateMeasures:
        if self.empty:
            return StateMeasures(0.0, (0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0.0)
        return measure_state(self.solid, ground_z=0.0)

    def distance(self, point: np.ndarray) -> float | None:
        """TCP-to-structure distance (m; 0 inside), None when there is no structure."""
        if self.empty:
            return None
        _, d, inside = closest_point(self.solid, point)
        return 0.0 if inside else d


def _standing(size: tuple[float, float, float], x: float, y: float, yaw: float) -> Block:
    """A block of ``size`` (m) standing on the table at ``x``, ``y`` (m), turned by ``yaw`` (rad) about z."""
    frame = np.eye(4)
    frame[:3, :3] = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0],
                              [0.0, 0.0, 1.0]])
    frame[:3, 3] = [x, y, size[2] / 2]
    return Block(size, frame)


def _vertex_move(solid: m3d.Manifold, a: np.ndarray, b: np.ndarray) -> float:
    """The farthest (m) that any vertex of ``solid`` moves between the transforms ``a`` and ``b : (4, 4)`` (the most
    over its bounding box's corners, which bounds it: the difference of two affine maps is affine)."""
    lo, hi = np.asarray(solid.bounding_box()).reshape(2, 3)
    corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return float(np.linalg.norm(corners @ (np.asarray(b) - np.asarray(a))[:3].T, axis=1).max())


def _translation(v: np.ndarray) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = v
    return t


#: the half-space z >= 0 within the cell (a segment never reaches into the table)
_ABOVE_TABLE = box((20.0, 20.0, 10.0), _translation(np.array([0.0, 0.0, 5.0])))
