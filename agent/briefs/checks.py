"""Whether a structure meets a brief's goal, and how far it is from it (issue 35).

Two readings of the same goal:

* **the exact check** (:func:`check`): from the state mesh by vertical rays 1 cm apart (:mod:`agent.briefs.geometry`),
  per family -- column: the highest material within ``radius`` of the point reaches the height (less the
  tolerance); canopy: the share of the rectangle whose cover reaches the height (and leaves ``open_below`` free
  under it); bridge: the two blocks in one connected part of the voxelised structure (1 cm voxels, 6-connected);
  shape: the built volume's intersection over union with the target (voxels of the initial blocks left out of both;
  a target mesh is read by the same rays, its parts united by the winding number, so that a mesh of a library
  shape's boxes is that shape) -- a success and a dense distance in [0, 1] (0 at success);
* **the goal vectors** of the goal-conditioned env (:func:`desired_map`, :func:`goal_distance`): a height map over the
  heights encoder's ``n x n`` cells (``heights16``: the scene's observation), in units of the play volume's height.
  The desired map holds per cell the height required (> 0), 0 where the field should stay clear, -1 where nothing
  is asked (the initial blocks' cells, and but for shapes the ring of :data:`FREE_RING` around what is
  required). The distance is the required height still missing (less the tolerance) over what is required,
  plus :data:`EXTRA_WEIGHT` times the height built where the field should stay clear, over the same; it is
  vectorised over leading axes, so that Hindsight Experience Replay recomputes rewards of relabelled goals
  (any achieved map is a goal met exactly: distance 0).

The structural check (``structural`` in a brief: it holds under its own weight) is the FE analysis of issue 31
(``geometry_service.lib.fe``, run by the printing scene with ``fe_analysis``, which the goal env switches on for a
structural brief): the agent never imports the geometry service and reads the verdict from the reply
(:func:`structural_holds`: the utilisation below 1), and says "not checked" where the FE did not run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.briefs.geometry import RAY_JITTER, Columns, columns, grid_axes, parts
from agent.briefs.models import Goal

#: the exact check's ray spacing (m)
CHECK_RES = 0.01
#: the goal distance's weight of height built where the field should stay clear
EXTRA_WEIGHT = 0.1
#: a required cell counts as met within this (m) below its height, in the goal vectors
GOAL_TOLERANCE = 0.02
#: cells this near (m) a required one ask nothing (a segment, 9 cm wide, covers them on its way)
FREE_RING = 0.05
#: the scene's reply fields that may carry an FE verdict, first found wins; else the utilisation decides
STRUCTURAL_FIELDS = ("fe_holds", "holds", "structure_holds")
#: the structure holds under its own weight while its largest von Mises stress stays below the strength
MAX_UTILISATION = 1.0


@dataclass(frozen=True)
class Check:
    """The exact check of one goal: ``success``, ``distance`` in [0, 1] (0 at success) and what was measured."""

    success: bool
    distance: float
    details: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"success": self.success, "distance": round(self.distance, 6), **self.details}


def structural_holds(info: Mapping[str, Any]) -> bool | None:
    """The FE verdict of a reply (``info``): a verdict field of :data:`STRUCTURAL_FIELDS`, else the scene's FE
    utilisation (``fe_utilisation``, max von Mises over strength, with the scene's ``fe_analysis``) below
    :data:`MAX_UTILISATION`; None when the reply has neither (the FE did not run)."""
    for key in STRUCTURAL_FIELDS:
        if info.get(key) is not None:
            return bool(info[key])
    u = info.get("fe_utilisation")
    if u is None or not math.isfinite(float(u)):
        return None
    return float(u) < MAX_UTILISATION


def read_columns(vertices: Any, faces: Any, cfg: Any, res: float = CHECK_RES) -> Columns:
    """The rays of the exact check over ``cfg``'s play field (a ``PrintingConfig``) through the state mesh."""
    xs, ys = grid_axes(tuple(cfg.field_center), tuple(cfg.field_size), res)
    return columns(np.asarray(vertices, dtype=np.float64).reshape(-1, 3),
                   np.asarray(faces, dtype=np.int64).reshape(-1, 3), xs, ys)


def check(goal: Goal, cols: Columns, cfg: Any, holds: bool | None = None) -> Check:
    """The exact check of ``goal`` on the structure read as ``cols``; ``holds``: the FE verdict (None: not known).
    A brief with ``structural`` fails when the verdict is False (unknown: the geometry decides, and the details
    say ``structural: not checked``)."""
    gx, gy = np.meshgrid(cols.xs, cols.ys, indexing="ij")
    if goal.kind == "column":
        x, y, h = goal.params
        tol, radius = goal.brief.tolerance, goal.brief.radius  # type: ignore[union-attr]
        near = np.hypot(gx - x, gy - y) <= radius
        top = float(cols.tops()[near].max()) if near.any() else 0.0
        ok, dist = top >= h - tol, max(0.0, (h - tol) - top) / h
        details: dict[str, Any] = {"top": round(top, 4), "height": round(h, 4)}
    elif goal.kind == "canopy":
        x0, y0, x1, y1, h = goal.params
        brief = goal.brief
        inside = (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
        covered = cols.tops() >= h - brief.tolerance  # type: ignore[union-attr]
        if brief.open_below > 0:  # type: ignore[union-attr]
            covered &= np.nan_to_num(cols.bottoms(), nan=0.0) >= brief.open_below  # type: ignore[union-attr]
        share = float(covered[inside].mean()) if inside.any() else 0.0
        need = brief.coverage  # type: ignore[union-attr]
        ok, dist = share >= need, max(0.0, need - share) / need
        details = {"coverage": round(share, 4), "needed": need, "height": round(h, 4)}
    elif goal.kind == "bridge":
        ok, dist, details = _bridge(goal, cols, cfg)
    else:
        ok, dist, details = _shape(goal, cols, cfg)
    if goal.brief.structural:
        details["structural"] = "not checked (the scene reports no FE verdict)" if holds is None else holds
        if holds is False:
            ok = False
            dist = max(dist, 1e-3)
    return Check(bool(ok), float(min(1.0, max(0.0, dist))), details)


def _block_voxels(goal: Goal, cols: Columns, nz: int) -> np.ndarray:
    gx, gy = np.meshgrid(cols.xs, cols.ys, indexing="ij")
    out = np.zeros((*cols.shape, nz), dtype=bool)
    zc = (np.arange(nz) + 0.5) * cols.res
    for b in goal.blocks:
        out |= b.contains(gx, gy)[:, :, None] & (zc <= b.top)[None, None, :]
    return out


def _bridge(goal: Goal, cols: Columns, cfg: Any) -> tuple[bool, float, dict[str, Any]]:
    a, b = goal.blocks
    occ = cols.occupancy(float(cfg.volume_height))
    labels, _ = parts(occ)
    la, lb = (_label_at(labels, cols, blk) for blk in (a, b))
    gap0 = max(1e-6, math.hypot(a.x - b.x, a.y - b.y) - a.half_diagonal - b.half_diagonal)
    if la and la == lb:
        ok, dist, gap = True, 0.0, 0.0
        clearance = goal.brief.clearance  # type: ignore[union-attr]
        if clearance > 0:  # room under the bridge half way between the blocks
            k = cols.index((a.x + b.x) / 2, (a.y + b.y) / 2)
            bottom = float(np.nan_to_num(cols.bottoms()[k], nan=0.0)) if k else 0.0
            ok = bottom >= clearance
            dist = 0.0 if ok else 0.5 * max(0.0, clearance - bottom) / clearance
    else:
        gap = _gap(labels, la, lb, cols.res) if la and lb else gap0
        ok, dist = False, min(1.0, gap / gap0)
    return ok, dist, {"connected": bool(la and la == lb), "gap": round(gap, 4), "initial_gap": round(gap0, 4)}


def _label_at(labels: np.ndarray, cols: Columns, blk: Any) -> int:
    k = cols.index(blk.x, blk.y)
    if k is None:
        return 0
    zi = min(labels.shape[2] - 1, int(blk.top / 2 / cols.res))
    return int(labels[k[0], k[1], zi])


def _gap(labels: np.ndarray, la: int, lb: int, res: float) -> float:
    """The least distance (m) between the voxels of two parts (their surfaces: every 4th voxel is enough here)."""
    from scipy.spatial import cKDTree

    pa, pb = np.argwhere(labels == la)[::4] * res, np.argwhere(labels == lb)[::4] * res
    if not len(pa) or not len(pb):
        return float("inf")
    d, _ = cKDTree(pa).query(pb)
    return float(max(0.0, d.min() - res))


def target_occupancy(goal: Goal, cols: Columns, nz: int) -> np.ndarray:
    """The shape goal's boxes (or its mesh) as voxels of ``cols``' grid (``(nx, ny, nz)`` bool): a voxel is the
    target's where its centre on the ray (the grid point shifted by the rays' jitter, as the built structure is
    read) lies inside a box -- or inside the mesh, read by the same rays."""
    if goal.mesh is not None:
        return _mesh_columns(goal, cols.xs, cols.ys).occupancy(nz * cols.res)
    zc = (np.arange(nz) + 0.5) * cols.res
    out = np.zeros((*cols.shape, nz), dtype=bool)
    for box, foot in zip(goal.boxes, _box_feet(goal.boxes, cols.xs, cols.ys), strict=True):
        out |= foot[:, :, None] & (np.abs(zc - box[2]) <= box[5] / 2)[None, None, :]
    return out


def _box_feet(boxes: tuple[tuple[float, ...], ...], xs: np.ndarray, ys: np.ndarray) -> list[np.ndarray]:
    """Per box (centre x, y, z, size x, y, z, yaw), which rays over ``xs`` x ``ys`` it stands over: the rays at
    their jittered x-y (:data:`agent.briefs.geometry.RAY_JITTER`), so that no grid point falls on a box's side and a
    box reads as a mesh of it does."""
    gx, gy = np.meshgrid(np.asarray(xs) + RAY_JITTER[0], np.asarray(ys) + RAY_JITTER[1], indexing="ij")
    feet = []
    for x, y, _, sx, sy, _, yaw in boxes:
        c, s = math.cos(yaw), math.sin(yaw)
        u, v = c * (gx - x) + s * (gy - y), -s * (gx - x) + c * (gy - y)
        feet.append((np.abs(u) <= sx / 2) & (np.abs(v) <= sy / 2))
    return feet


def _mesh_columns(goal: Goal, xs: np.ndarray, ys: np.ndarray) -> Columns:
    """The rays over ``xs`` x ``ys`` through the goal's target mesh (its closed parts united), kept with the mesh."""
    mesh = goal.mesh
    assert mesh is not None
    key = ("columns", xs.tobytes(), ys.tobytes())
    if key not in mesh.cache:
        mesh.cache[key] = columns(mesh.vertices, mesh.faces, xs, ys, winding=True)
    cols: Columns = mesh.cache[key]
    return cols


def _shape(goal: Goal, cols: Columns, cfg: Any) -> tuple[bool, float, dict[str, Any]]:
    nz = max(1, round(float(cfg.volume_height) / cols.res))
    built = cols.occupancy(float(cfg.volume_height))
    target = target_occupancy(goal, cols, nz)
    keep = ~_block_voxels(goal, cols, nz)
    inter, union = int((built & target & keep).sum()), int(((built | target) & keep).sum())
    iou = inter / union if union else 0.0
    need = goal.brief.iou  # type: ignore[union-attr]
    return iou >= need, max(0.0, need - iou) / need, {"iou": round(iou, 4), "needed": need}


# ------------------------------------------------------------------------------------------------ goal vectors
def cell_centres(cfg: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The x and y (m) of the heights encoder's ``n`` cells per side: each the mean of the SDF grid's points it
    takes (``sdf_shape`` points from edge to edge of the field)."""
    (cx, cy), (sx, sy) = cfg.field_center, cfg.field_size
    px, py = (np.linspace(c - s / 2, c + s / 2, int(k)) for c, s, k in ((cx, sx, cfg.sdf_shape[0]),
                                                                         (cy, sy, cfg.sdf_shape[1])))
    return px.reshape(n, -1).mean(axis=1), py.reshape(n, -1).mean(axis=1)


def desired_map(goal: Goal, cfg: Any, n: int = 16) -> np.ndarray:
    """``(n * n,)`` float32, x-major as the heights encoder: the desired goal of ``goal`` (see the module doc)."""
    xs, ys = cell_centres(cfg, n)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    vh = float(cfg.volume_height)
    cell = float(xs[1] - xs[0]) if n > 1 else float(cfg.field_size[0])
    out = np.zeros((n, n))
    for b in goal.blocks:
        out[b.contains(gx, gy, margin=cell / 2)] = -1.0
    if goal.kind == "column":
        x, y, h = goal.params
        near = np.hypot(gx - x, gy - y) <= max(goal.brief.radius, 0.75 * cell)  # type: ignore[union-attr]
        out[near] = h / vh
    elif goal.kind == "canopy":
        x0, y0, x1, y1, h = goal.params
        out[(gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)] = h / vh
    elif goal.kind == "bridge":
        a, b = goal.blocks
        d = np.array([b.x - a.x, b.y - a.y])
        t = np.clip(((gx - a.x) * d[0] + (gy - a.y) * d[1]) / max(1e-12, float(d @ d)), 0.0, 1.0)
        line = np.hypot(gx - (a.x + t * d[0]), gy - (a.y + t * d[1])) <= 0.6 * cell
        free = ~(a.contains(gx, gy) | b.contains(gx, gy))
        out[line & free] = min(a.top, b.top) / vh
    elif goal.mesh is not None:  # the highest target over each cell's centre, as for boxes
        tops = _mesh_columns(goal, xs, ys).tops()
        foot = tops > 0
        out[foot] = np.maximum(out[foot], tops[foot] / vh)
    else:
        for box, foot in zip(goal.boxes, _box_feet(goal.boxes, xs, ys), strict=True):
            out[foot] = np.maximum(out[foot], (box[2] + box[5] / 2) / vh)
    if goal.kind != "shape":  # a segment is wider than a cell: the ring around what is asked is free to use
        req = np.argwhere(out > 0)
        if len(req):
            cx, cy = xs[req[:, 0]], ys[req[:, 1]]
            near = np.min(np.hypot(gx[..., None] - cx, gy[..., None] - cy), axis=-1) <= FREE_RING
            out[(out == 0) & near] = -1.0
    return out.reshape(-1).astype(np.float32)


def goal_distance(achieved: np.ndarray, desired: np.ndarray, volume_height: float = 0.5) -> np.ndarray:
    """The goal distance of height maps ``achieved``, ``desired`` : ``(..., k)`` -> ``(...)`` float (module doc);
    a required cell within :data:`GOAL_TOLERANCE` of its height lacks nothing."""
    a, d = np.asarray(achieved, dtype=np.float64), np.asarray(desired, dtype=np.float64)
    req = d > 0
    total = np.maximum((d * req).sum(axis=-1), 1e-9)
    short = (np.maximum(d - a - GOAL_TOLERANCE / volume_height, 0.0) * req).sum(axis=-1)
    extra = (np.maximum(a, 0.0) * (d == 0)).sum(axis=-1)
    return np.asarray((short + EXTRA_WEIGHT * extra) / total)


def goal_met(achieved: np.ndarray, desired: np.ndarray, volume_height: float) -> np.ndarray:
    """``(...)`` bool: every required cell within :data:`GOAL_TOLERANCE` of its height."""
    a, d = np.asarray(achieved, dtype=np.float64), np.asarray(desired, dtype=np.float64)
    gap = np.where(d > 0, d - a, -np.inf).max(axis=-1)
    return np.asarray(gap <= GOAL_TOLERANCE / volume_height)
