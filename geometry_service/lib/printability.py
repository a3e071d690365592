"""Printability of a candidate on the state, and the printed segment (the paper's CAD script, Fig. 16).

All work happens in the candidate's layer frame (see :mod:`candidate`): the candidate is the axis-aligned cuboid
``[-size/2, size/2]`` and the build direction is +z. Steps:

1. tilt of the nozzle from vertical > ``max_tilt`` -> ``tilt_exceeded``;
2. intersection I = candidate ^ state (manifold3d); empty -> ``no_intersection``, below
   ``min_intersection_fraction`` of the candidate -> ``intersection_too_small``;
3. I's triangles that do not lie on the candidate's boundary are state surface inside the candidate:
   facing the build direction within ``support_angle`` -> support; facing the nozzle's opposite within
   ``blocking_angle`` -> blocking (the state overhangs inside the candidate); the rest -> lateral contact;
4. support area < ``min_support_fraction`` of the footprint -> ``lateral_attachment``; blocking area above
   ``max_blocking_fraction`` -> ``blocked``;
5. segment = (candidate ^ blend) - state, where the blend grows from each support plane upwards at
   ``overhang_angle`` (the "missing corners", see :func:`_blend`); a segment below ``min_segment_fraction``
   -> ``blocked``;
6. ratio = 1 - V(I) / V(candidate): the normalised inverse intersection volume (more printed volume, higher).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import manifold3d as m3d
import numpy as np

from geometry_service.lib.candidate import Candidate
from geometry_service.lib.mesh import from_manifold
from geometry_service.lib.tolerances import AREA_EPS, ON_CANDIDATE_FACE, VOLUME_EPS, PrintParams

logger = logging.getLogger(__name__)

REASONS = ("ok", "tilt_exceeded", "no_intersection", "intersection_too_small", "lateral_attachment", "blocked")
_OCTAGON = np.array([[math.cos(a), math.sin(a)] for a in np.arange(8) * math.pi / 4])


@dataclass
class Printability:
    """The answer for one candidate. Areas in m^2, volumes in m^3, tilt in rad."""

    printable: bool
    ratio: float
    reason: str
    tilt: float
    intersection_volume: float
    support_area: float
    contact_area: float
    blocking_area: float
    candidate: Candidate
    #: the printed segment in layer coordinates (None unless printable)
    segment_layer: m3d.Manifold | None = None
    #: candidate ^ blend in layer coordinates: overlaps the state by ``embed_depth``; what the union adds
    blend_layer: m3d.Manifold | None = None

    @property
    def segment_volume(self) -> float:
        return float(self.segment_layer.volume()) if self.segment_layer is not None else 0.0

    def segment_world(self) -> m3d.Manifold | None:
        """The printed segment in world coordinates."""
        if self.segment_layer is None:
            return None
        return self.segment_layer.transform(self.candidate.layer_frame[:3, :4])

    def addition_world(self) -> m3d.Manifold | None:
        """What :meth:`booleans.PrintState.add` unites with the state (the segment plus its 1 mm embedding)."""
        if self.blend_layer is None:
            return None
        return self.blend_layer.transform(self.candidate.layer_frame[:3, :4])


def _refuse(reason: str, candidate: Candidate, tilt: float, volume: float = 0.0, support: float = 0.0,
            contact: float = 0.0, blocking: float = 0.0) -> Printability:
    return Printability(False, 0.0, reason, tilt, volume, support, contact, blocking, candidate)


def evaluate(state: m3d.Manifold, candidate: Candidate, params: PrintParams | None = None) -> Printability:
    """Decide whether ``candidate`` prints on ``state`` (a world-frame solid) and build its segment."""
    p = params or PrintParams()
    tilt = candidate.tilt
    if tilt > p.max_tilt + 1e-12:
        return _refuse("tilt_exceeded", candidate, tilt)
    # booleans against the (large) state happen in the world frame, where manifold3d keeps the state's collider
    # between calls; only the small intersection is moved into the layer frame
    inter_world = state ^ candidate.solid_world()
    volume = float(inter_world.volume())
    if volume <= VOLUME_EPS:
        return _refuse("no_intersection", candidate, tilt, volume)
    if volume < p.min_intersection_fraction * candidate.volume:
        return _refuse("intersection_too_small", candidate, tilt, volume)
    inter = inter_world.transform(candidate.world_to_layer[:3, :4])
    tri, normals, areas = _state_faces_inside(inter, candidate.size)
    nz = normals[:, 2]
    support = nz >= math.cos(p.support_angle)
    blocking = nz <= -math.cos(p.blocking_angle)
    support_area = float(areas[support].sum())
    blocking_area = float(areas[blocking].sum())
    contact_area = float(areas[~support & ~blocking].sum())
    areas_out = (volume, support_area, contact_area, blocking_area)
    if support_area < max(AREA_EPS, p.min_support_fraction * candidate.footprint):
        return _refuse("lateral_attachment", candidate, tilt, *areas_out)
    if blocking_area > p.max_blocking_fraction * candidate.footprint:
        return _refuse("blocked", candidate, tilt, *areas_out)
    blend = _blend(tri[support], normals[support], candidate.size, p) ^ candidate.solid_layer()
    segment = blend - inter  # = blend - state, as the blend lies inside the candidate
    if segment.volume() < p.min_segment_fraction * candidate.volume:
        return _refuse("blocked", candidate, tilt, *areas_out)
    ratio = float(min(1.0, max(0.0, 1.0 - volume / candidate.volume)))
    return Printability(True, ratio, "ok", tilt, *areas_out, candidate=candidate, segment_layer=segment,
                        blend_layer=blend)


def _state_faces_inside(inter: m3d.Manifold, size: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangles of the intersection that are state surface (not candidate boundary).

    Returns ``triangles : (k, 3, 3)``, unit ``normals : (k, 3)`` and ``areas : (k,)``, layer coordinates."""
    v, f = from_manifold(inter)
    tri = v[f]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    double_area = np.linalg.norm(cross, axis=1)
    keep = double_area > 1e-18
    tri, cross, double_area = tri[keep], cross[keep], double_area[keep]
    normals = cross / double_area[:, None]
    half = 0.5 * size
    on_boundary = np.zeros(len(tri), dtype=bool)
    for axis in range(3):
        for sign in (-1.0, 1.0):
            on_plane = np.all(np.abs(tri[:, :, axis] - sign * half[axis]) < ON_CANDIDATE_FACE, axis=1)
            on_boundary |= on_plane & (normals[:, axis] * sign > 0.99)
    return tri[~on_boundary], normals[~on_boundary], 0.5 * double_area[~on_boundary]


def _blend(tri: np.ndarray, normals: np.ndarray, size: np.ndarray, p: PrintParams) -> m3d.Manifold:
    """Union of hulls rising from the support surfaces at the overhang angle up past the candidate's top.

    tri : (k, 3, 3) support triangles in layer coordinates, normals : (k, 3). The triangles of one support plane
    share one hull: exact for a convex support region (the hull of a convex region is the union of its
    triangles' hulls); for a non-convex or split one the hull also spans the gaps in that plane, i.e. the
    segment bridges them, as a printer does between two supports at one height. One hull per plane instead of
    one per triangle took printability from 5.9 to 2.5 ms on a 30-segment state (fewer overlapping hulls)."""
    groups: dict[tuple[int, ...], list[int]] = {}
    offsets = np.einsum("ij,ij->i", normals, tri[:, 0])
    keys = np.round(np.column_stack([normals * 1e3, offsets * 1e5])).astype(np.int64)
    for i, key in enumerate(map(tuple, keys)):
        groups.setdefault(key, []).append(i)
    hulls = [_rising_hull(tri[members].reshape(-1, 3), size, p) for members in groups.values()]
    return m3d.Manifold.batch_boolean(hulls, m3d.OpType.Add) if len(hulls) > 1 else hulls[0]


def _rising_hull(pts: np.ndarray, size: np.ndarray, p: PrintParams) -> m3d.Manifold:
    """Hull of ``pts : (n, 3)`` (embedded ``embed_depth`` downwards) and their octagon-grown copies at the top."""
    top = 0.5 * size[2] + p.bead_width
    grow = (top - pts[:, 2]) * math.tan(p.overhang_angle)
    rim = np.empty((len(pts), 8, 3))
    rim[:, :, 0] = pts[:, None, 0] + grow[:, None] * _OCTAGON[None, :, 0]
    rim[:, :, 1] = pts[:, None, 1] + grow[:, None] * _OCTAGON[None, :, 1]
    rim[:, :, 2] = top
    below = pts - np.array([0.0, 0.0, p.embed_depth])
    return m3d.Manifold.hull_points(np.vstack([pts, below, rim.reshape(-1, 3)]))
