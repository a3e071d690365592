"""Slicing a printable segment into a tool path: layers parallel to the TCP plane, outline plus infill.

Layers are cut at the planes z = z_min + (k + 1/2) * layer_height of the layer frame (see :mod:`candidate`) with
``Manifold.slice`` (about 100x faster than trimesh's ``section_multiplane`` here) and printed with the nozzle tip
half a layer higher, at the layer's top, as a slicer does. Each layer gets its outline inset by half a bead,
then a zig-zag infill of lines one bead apart inside the outline, alternating between the layer's x and y
directions. The path starts at the action pose (the candidate's centre) and ends
``retract_height`` above the segment's top, straight up from the last bead (both ``layer == -1``): going back to
the action pose would drive the nozzle through what it just printed.

Robustness (the paper's script failed on about 5 % of cases): a section too thin for the bead is inset by
ever smaller amounts down to a hair, so every non-empty section gets an outline; the only failure left is a
segment with no section at all, which :func:`plan` reports as :class:`NotPrintable`.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import manifold3d as m3d
import numpy as np

from geometry_service.errors import GeometryInputError, NotPrintable
from geometry_service.lib.candidate import to_frame
from geometry_service.lib.printability import Printability
from geometry_service.lib.tolerances import LENGTH_EPS, MAX_PATH_LINES, PrintParams

logger = logging.getLogger(__name__)

#: insets tried, in multiples of the bead width, before giving up on a bead-wide outline
_INSETS = (0.5, 0.25, 0.0625, 1e-3)


@dataclass
class ToolPath:
    """Waypoints in world coordinates; the move *into* waypoint i extrudes when ``extrude[i]``.

    positions : (n, 3) float; extrude : (n,) bool; layer : (n,) int (-1 at the action pose and the retract point);
    layer_heights : (k,) float, z of each layer's top in the layer frame, where the nozzle tip runs (the section is
    cut through the layer's middle, half a layer lower); quaternion : (4,) nozzle orientation."""

    positions: np.ndarray
    extrude: np.ndarray
    layer: np.ndarray
    layer_heights: np.ndarray
    quaternion: np.ndarray
    extrude_length: float
    travel_length: float
    print_time: float
    volume: float
    layer_frame: np.ndarray

    @property
    def layer_count(self) -> int:
        return len(self.layer_heights)

    @property
    def path_length(self) -> float:
        return self.extrude_length + self.travel_length


def plan(result: Printability, params: PrintParams | None = None) -> ToolPath:
    """The tool path of a printable candidate. Raises :class:`NotPrintable` otherwise."""
    p = params or PrintParams()
    seg = result.segment_layer
    if not result.printable or seg is None:
        raise NotPrintable(f"expected a printable candidate, got reason {result.reason!r}",
                           extra={"reason": result.reason})
    bb = seg.bounding_box()
    z0, z1 = float(bb[2]), float(bb[5])
    n = max(1, math.floor((z1 - z0) / p.layer_height + 1e-9))
    lines = n * (1 + max(bb[3] - bb[0], bb[4] - bb[1]) / p.bead_width)
    if lines > MAX_PATH_LINES:
        raise GeometryInputError(f"expected a tool path of at most {MAX_PATH_LINES} lines, got about {lines:.0f} "
                                 f"({n} layers of {p.layer_height} m, bead width {p.bead_width} m)")
    xys: list[np.ndarray] = []
    flags: list[np.ndarray] = [np.zeros(1, dtype=bool)]
    counts: list[int] = []
    used: list[float] = []
    for top, xy, ext in _layers(seg, z0, z1, n, p):
        used.append(top)
        xys.append(xy)
        flags.append(ext)
        counts.append(len(xy))
    if not used:
        raise NotPrintable("expected a segment with at least one non-empty layer, got none",
                           extra={"reason": "no_layers"})
    # the action pose, the layers' moves at their tops, then off the last layer straight up the build direction,
    # clear of the segment's top
    local = np.zeros((sum(counts) + 2, 3))
    local[1:-1, :2] = np.concatenate(xys)
    local[1:-1, 2] = np.repeat(used, counts)
    local[-1, :2], local[-1, 2] = local[-2, :2], z1 + p.retract_height
    flags.append(np.zeros(1, dtype=bool))
    layers = np.full(len(local), -1)
    layers[1:-1] = np.repeat(np.arange(len(used)), counts)
    extrude = np.concatenate(flags)
    step = np.linalg.norm(np.diff(local, axis=0), axis=1)
    ext_len = float(step[extrude[1:]].sum())
    travel_len = float(step[~extrude[1:]].sum())
    return ToolPath(
        positions=to_frame(local, result.candidate.layer_frame), extrude=extrude, layer=layers,
        layer_heights=np.asarray(used), quaternion=result.candidate.quaternion, extrude_length=ext_len,
        travel_length=travel_len, print_time=ext_len / p.feed_rate + travel_len / p.travel_rate,
        volume=result.segment_volume, layer_frame=result.candidate.layer_frame,
    )


def _layers(seg: m3d.Manifold, z0: float, z1: float, n: int, p: PrintParams,
            moves: Callable[[m3d.CrossSection, float, bool], tuple[np.ndarray, np.ndarray]] | None = None
            ) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
    """The ``n`` layers of ``seg`` (layer frame, z from ``z0`` to ``z1``) that have moves, bottom up: their top (where
    the nozzle tip runs), ``xy : (m, 2)`` and ``extrude : (m,)`` (:func:`_layer_moves`, or ``moves``), alternating
    the infill's direction."""
    heights = z0 + (np.arange(n) + 0.5) * p.layer_height  # each layer's section is cut through its middle
    tops = heights + 0.5 * p.layer_height  # and printed with the nozzle tip at its top, on the bead it lays
    if heights[-1] >= z1:  # a segment thinner than one layer: one layer through its middle, up to its top
        heights, tops = np.array([0.5 * (z0 + z1)]), np.array([z1])
    for k, z in enumerate(heights):
        section = seg.slice(float(z))
        if section.is_empty():
            continue
        xy, ext = (moves or _layer_moves)(section, p.bead_width, bool(k % 2))
        if len(xy):
            yield float(tops[k]), xy, ext


def _layer_moves(section: m3d.CrossSection, bead: float, vertical: bool) -> tuple[np.ndarray, np.ndarray]:
    """Outline loops then infill lines of one section. Returns ``xy : (m, 2)`` and ``extrude : (m,)``."""
    outline = m3d.CrossSection()
    for factor in _INSETS:
        outline = section.offset(-factor * bead, m3d.JoinType.Miter)
        if not outline.is_empty():
            break
    if outline.is_empty():
        return np.zeros((0, 2)), np.zeros(0, dtype=bool)
    xy: list[np.ndarray] = []
    ext: list[np.ndarray] = []
    for loop in outline.to_polygons():
        loop = np.asarray(loop, dtype=np.float64)
        xy += (loop, loop[:1])  # closed: back to its first point
        e = np.ones(len(loop) + 1, dtype=bool)
        e[0] = False
        ext.append(e)
    core = section.offset(-(_INSETS[0] + 1.0) * bead, m3d.JoinType.Miter)
    if not core.is_empty():
        lines = _infill(core.to_polygons(), bead, vertical)
        if len(lines):
            xy.append(lines.reshape(-1, 2))
            e = np.zeros(2 * len(lines), dtype=bool)
            e[1::2] = True
            ext.append(e)
    if not xy:
        return np.zeros((0, 2)), np.zeros(0, dtype=bool)
    return np.concatenate(xy), np.concatenate(ext)


def _infill(loops: list[np.ndarray], spacing: float, vertical: bool) -> np.ndarray:
    """Zig-zag scan lines inside ``loops`` (even-odd). Returns ``lines : (k, 2, 2)`` (start, end).

    The scan lines are at constant ``w`` (y, or x with ``vertical``), spaced ``spacing`` and centred on the loops'
    extent; an edge ``a -> b`` crosses the levels ``L`` with ``min(a_w, b_w) <= L < max(a_w, b_w)`` (found by
    bisection in the sorted levels), at ``a_u + t (b_u - a_u)``, ``t = (L - a_w) / (b_w - a_w)``. In Python floats:
    a section's few edges and lines cost less so than numpy's per-call overhead (issue 34: 2.6x faster), the same
    values as the vectorised form bit for bit (``tests/geometry_service/test_toolpath_infill.py``)."""
    u, w = (1, 0) if vertical else (0, 1)  # scan along u at constant w
    edges: list[tuple[float, float, float, float]] = []  # a_u, a_w, b_u, b_w
    for lp in loops:
        pts = np.asarray(lp, dtype=np.float64).tolist()
        for i, a in enumerate(pts):
            b = pts[i + 1] if i + 1 < len(pts) else pts[0]
            edges.append((a[u], a[w], b[u], b[w]))
    if not edges:
        return np.zeros((0, 2, 2))
    lo = min(e[1] for e in edges)
    hi = max(e[1] for e in edges)
    count = math.floor((hi - lo) / spacing)
    if count < 1:
        levels = [0.5 * (lo + hi)]
    else:
        base = lo + (hi - lo - (count - 1) * spacing) / 2
        levels = [base + float(k) * spacing for k in range(count)]
    hits: list[tuple[int, float, float]] = []  # line, sort key along it, the crossing
    for au, aw, bu, bw in edges:
        if aw == bw:
            continue
        d = bw - aw
        denom = 1.0 if abs(d) < 1e-300 else d
        du = bu - au
        for k in range(bisect.bisect_left(levels, min(aw, bw)), bisect.bisect_left(levels, max(aw, bw))):
            at = au + (levels[k] - aw) / denom * du
            hits.append((k, -at if k % 2 == 1 else at, at))  # zig-zag: odd lines run backwards
    if not hits or len(hits) % 2:
        return np.zeros((0, 2, 2))
    hits.sort()  # by line, then along it (a tie in both is the same crossing: the order of ties does not matter)
    flat: list[float] = []  # x0, y0, x1, y1 of each line
    for (k0, _, start), (k1, _, end) in zip(hits[0::2], hits[1::2], strict=True):
        if k0 != k1:  # cannot happen for closed loops; be safe
            return np.zeros((0, 2, 2))
        if abs(end - start) > LENGTH_EPS:
            lvl = levels[k0]
            flat += (lvl, start, lvl, end) if vertical else (start, lvl, end, lvl)
    return np.array(flat, dtype=np.float64).reshape(-1, 2, 2)
