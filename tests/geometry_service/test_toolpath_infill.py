"""The tool path's layer moves in Python floats (issue 34) against the vectorised form they replaced, bit for bit: the
infill of random loops (holes, several loops, both directions, edges along the scan lines, a section thinner than a
bead) and whole tool paths of random printable candidates on grown states (against the plan as it was)."""

from __future__ import annotations

import math

import manifold3d as m3d
import numpy as np

from geometry_service.lib import toolpath
from geometry_service.lib.candidate import to_frame
from geometry_service.lib.printability import Printability, evaluate
from geometry_service.lib.scenarios import grow_state, random_supported_candidate
from geometry_service.lib.tolerances import LENGTH_EPS, PrintParams
from geometry_service.lib.toolpath import ToolPath


def _infill_vectorised(loops: list[np.ndarray], spacing: float, vertical: bool) -> np.ndarray:
    """The infill as it was before issue 34 (every edge against every level in numpy)."""
    pts = [np.asarray(lp, dtype=np.float64) for lp in loops]
    a = np.vstack(pts)
    b = np.vstack([np.roll(lp, -1, axis=0) for lp in pts])
    u, w = (1, 0) if vertical else (0, 1)
    lo, hi = a[:, w].min(), a[:, w].max()
    count = math.floor((hi - lo) / spacing)
    if count < 1:
        levels = np.array([0.5 * (lo + hi)])
    else:
        levels = lo + (hi - lo - (count - 1) * spacing) / 2 + np.arange(count) * spacing
    aw, bw = a[:, w][:, None], b[:, w][:, None]
    crosses = (aw > levels[None, :]) != (bw > levels[None, :])
    denom = np.where(np.abs(bw - aw) < 1e-300, 1.0, bw - aw)
    t = (levels[None, :] - aw) / denom
    at = a[:, u][:, None] + t * (b[:, u][:, None] - a[:, u][:, None])
    edge, line = np.nonzero(crosses)
    if len(edge) == 0:
        return np.zeros((0, 2, 2))
    along = at[edge, line]
    order = np.lexsort((np.where(line % 2 == 1, -along, along), line))
    along, line = along[order], line[order]
    if len(along) % 2 or np.any(line[0::2] != line[1::2]):
        return np.zeros((0, 2, 2))
    start, end, lvl = along[0::2], along[1::2], levels[line[0::2]]
    keep = np.abs(end - start) > LENGTH_EPS
    out = np.empty((int(keep.sum()), 2, 2))
    out[:, 0, u], out[:, 1, u] = start[keep], end[keep]
    out[:, 0, w] = out[:, 1, w] = lvl[keep]
    return out


def _layer_moves_vectorised(section: m3d.CrossSection, bead: float, vertical: bool) -> tuple[np.ndarray, np.ndarray]:
    outline = m3d.CrossSection()
    for factor in toolpath._INSETS:
        outline = section.offset(-factor * bead, m3d.JoinType.Miter)
        if not outline.is_empty():
            break
    xy: list[np.ndarray] = []
    ext: list[np.ndarray] = []
    for loop in outline.to_polygons():
        loop = np.asarray(loop, dtype=np.float64)
        xy.append(np.vstack([loop, loop[:1]]))
        ext.append(np.r_[False, np.ones(len(loop), dtype=bool)])
    if not outline.is_empty():
        core = section.offset(-(toolpath._INSETS[0] + 1.0) * bead, m3d.JoinType.Miter)
        if not core.is_empty():
            lines = _infill_vectorised(core.to_polygons(), bead, vertical)
            if len(lines):
                xy.append(lines.reshape(-1, 2))
                ext.append(np.tile([False, True], len(lines)))
    if not xy:
        return np.zeros((0, 2)), np.zeros(0, dtype=bool)
    return np.vstack(xy), np.concatenate(ext)


def _plan_before(result: Printability, p: PrintParams) -> ToolPath:
    """:func:`toolpath.plan` as it was before issue 34 (a layer's points stacked per layer), for a printable
    candidate."""
    seg = result.segment_layer
    assert result.printable and seg is not None
    bb = seg.bounding_box()
    z0, z1 = float(bb[2]), float(bb[5])
    n = max(1, math.floor((z1 - z0) / p.layer_height + 1e-9))
    points, flags, layers = [np.zeros((1, 3))], [np.zeros(1, dtype=bool)], [np.full(1, -1)]
    used: list[float] = []
    for top, xy, ext in toolpath._layers(seg, z0, z1, n, p, _layer_moves_vectorised):
        used.append(top)
        points.append(np.column_stack([xy, np.full(len(xy), top)]))
        flags.append(ext)
        layers.append(np.full(len(xy), len(used) - 1))
    end = points[-1][-1].copy()
    end[2] = z1 + p.retract_height
    points.append(end[None, :])
    flags.append(np.zeros(1, dtype=bool))
    layers.append(np.full(1, -1))
    local = np.vstack(points)
    extrude = np.concatenate(flags)
    step = np.linalg.norm(np.diff(local, axis=0), axis=1)
    ext_len, travel_len = float(step[extrude[1:]].sum()), float(step[~extrude[1:]].sum())
    return ToolPath(positions=to_frame(local, result.candidate.layer_frame), extrude=extrude,
                    layer=np.concatenate(layers), layer_heights=np.asarray(used),
                    quaternion=result.candidate.quaternion, extrude_length=ext_len, travel_length=travel_len,
                    print_time=ext_len / p.feed_rate + travel_len / p.travel_rate, volume=result.segment_volume,
                    layer_frame=result.candidate.layer_frame)


def _random_sections(rng: np.random.Generator, n: int) -> list[m3d.CrossSection]:
    """Sections as the slicer meets them: turned rectangles, unions and differences of them (holes, several
    islands), circles, slivers thinner than a bead."""
    out = []
    for _ in range(n):
        parts = []
        for _ in range(int(rng.integers(1, 4))):
            w, h = rng.uniform(0.002, 0.06, 2)
            sq = m3d.CrossSection.square((w, h), center=True).rotate(float(rng.uniform(0, 360)))
            parts.append(sq.translate(tuple(rng.uniform(-0.03, 0.03, 2))))
        cs = parts[0]
        for q in parts[1:]:
            cs = cs - q if rng.random() < 0.3 else cs + q
        if rng.random() < 0.2:
            cs = cs + m3d.CrossSection.circle(float(rng.uniform(0.003, 0.02)), 24)
        out.append(cs)
    out.append(m3d.CrossSection.square((0.04, 0.04), center=True))  # axis-aligned: edges along the scan lines
    out.append(m3d.CrossSection.square((0.04, 0.001), center=True))  # thinner than a bead
    return out


def _same(a: np.ndarray, b: np.ndarray) -> None:
    assert a.shape == b.shape and a.dtype == b.dtype
    np.testing.assert_array_equal(a, b)


def test_infill_and_layer_moves_equal_the_vectorised_form_bit_for_bit() -> None:
    bead = PrintParams().bead_width
    lines = 0
    for cs in _random_sections(np.random.default_rng(34), 300):
        for vertical in (False, True):
            loops = cs.to_polygons()
            if loops:
                got = toolpath._infill(loops, bead, vertical)
                _same(got, _infill_vectorised(loops, bead, vertical))
                lines += len(got)
            for spacing in (bead, 0.3 * bead):
                if loops:
                    _same(toolpath._infill(loops, spacing, vertical), _infill_vectorised(loops, spacing, vertical))
            xy, ext = toolpath._layer_moves(cs, bead, vertical)
            want_xy, want_ext = _layer_moves_vectorised(cs, bead, vertical)
            _same(xy, want_xy)
            _same(ext, want_ext)
    assert lines > 1000  # the sections had infill to compare


def test_tool_paths_of_random_candidates_are_as_before() -> None:
    rng = np.random.default_rng(3434)
    params = PrintParams()
    results = []
    for s in range(3):
        state = grow_state(np.random.default_rng(s), segments=5)
        for _ in range(25):
            r = evaluate(state.solid, random_supported_candidate(rng, state, max_tilt=math.radians(50)), params)
            if r.printable:
                results.append(r)
    assert len(results) >= 30
    got = [toolpath.plan(r, params) for r in results]
    want = [_plan_before(r, params) for r in results]
    for g, w in zip(got, want, strict=True):
        for field in ("positions", "extrude", "layer", "layer_heights"):
            _same(getattr(g, field), getattr(w, field))
        assert (g.extrude_length, g.travel_length, g.print_time) == (w.extrude_length, w.travel_length, w.print_time)
