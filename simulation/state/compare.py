"""The paper's Fig. 12 as a table and a picture: CAE-144 and CAE-256 against CP-1, CP-4 and CP-12 on the same
unseen states (a data folder's validation split, :mod:`simulation.state.data`), and ``encode`` of one file.

Per method (:func:`compare`): the bottleneck size (values out), the compression ratio ``1 - values / 64^3`` (the
paper's percentages: CAE-144 99.945 %), and over the states the mean MSE (m^2), the mean absolute and RMS error
near the surface (voxels with ``|true SDF| < 2`` voxel edges, mm), the mean IoU of the solids (SDF < 0 in the input
and in the reconstruction), and the p50 encode and decode times per state (batch 1, ms). A CAE trained on a truncated
SDF (issue 34) is measured against the SDF clamped as it was (its MSE then leaves out the far field; the near-surface
error and the IoU are the same either way, the clamp lying beyond the near band). MSE alone misleads: most
of a 64^3 grid is far from the surface, where any smooth approximation does well. The same figures per printed
segment count (bins of 5) show whether the error grows with the structure.

The CAE rows need trained weights files (:func:`simulation.state.cae.save_weights`, ``deepbuilder cae train``);
without one a row is skipped with a note. CP needs none (CP-ALS, :class:`~simulation.state.encoders.CPEncoder`).

The picture (:func:`render_figure`): a row per state, the input surface (white) and each method's reconstructed
surface (blue) side by side, as the paper's figure. Surfaces are extracted with manifold3d's marching tetrahedra
(``Manifold.level_set``) on the trilinear interpolation of the grid (scikit-image is not installed) and drawn with
matplotlib.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import manifold3d as m3d
import numpy as np

from geometry_service.lib import Grid, from_manifold
from simulation.state.data import CAEDataset
from simulation.state.encoders import Encoder, make_encoder
from simulation.state.grid import play_volume_grid, state_sdf
from simulation.state.train_cae import reconstruction_metrics
from simulation.worker.scenes.printing_spec import PrintingConfig

logger = logging.getLogger(__name__)

#: the methods of Fig. 12, in its order
METHODS: tuple[str, ...] = ("cae144", "cae256", "cp1", "cp4", "cp12")
LABELS = {"cae144": "CAE-144", "cae256": "CAE-256", "cp1": "CP-1", "cp4": "CP-4", "cp12": "CP-12", "cp4t": "CP-4t",
          "raw": "raw"}
SEGMENT_BIN = 5


def _p50(values: Sequence[float]) -> float:
    return float(np.median(values)) if values else math.nan


def _segment_bin(n: int) -> str:
    if n == 0:
        return "0"
    lo = (n - 1) // SEGMENT_BIN * SEGMENT_BIN + 1
    return f"{lo}-{lo + SEGMENT_BIN - 1}"


def make_methods(weights: Mapping[str, Path | str | None], grid_shape: Sequence[int],
                 grid_bounds: np.ndarray, methods: Sequence[str] = METHODS
                 ) -> tuple[dict[str, Encoder], dict[str, str]]:
    """The encoders of ``methods`` (``weights["cae144"]`` etc. for the CAEs) and a note per skipped one (a CAE
    without a weights file); a weights file that does not load raises its ``WeightsError``."""
    encoders: dict[str, Encoder] = {}
    skipped: dict[str, str] = {}
    for name in methods:
        if name.startswith("cae"):
            w = weights.get(name)
            if w is None:
                skipped[name] = "no weights file given (train one: deepbuilder cae train --latent " \
                                f"{name[3:]})"
                continue
            encoders[name] = make_encoder(name, grid_shape, w, grid_bounds=grid_bounds)  # a bad file raises
            continue
        encoders[name] = make_encoder(name, grid_shape, grid_bounds=grid_bounds)
    return encoders, skipped


def compare(data: Path | str, *, weights: Mapping[str, Path | str | None] | None = None, count: int = 50,
            split: str = "val", methods: Sequence[str] = METHODS, threads: int = 1, progress: bool = True,
            keep: Sequence[int] = ()) -> dict[str, Any]:
    """Fig. 12's figures on the first ``count`` states of ``data``'s ``split`` (see the module doc).

    Returns ``{"states", "split", "data", "rows": [...], "skipped": {name: note}, "by_segments": {name: [...]},
    "recon": {name: {i: (64, 64, 64)}}}`` where ``recon`` holds the reconstructions of the states ``keep`` (for
    the picture). Every row: ``method``, ``label``, ``bottleneck``, ``compression_ratio`` (%), ``mse``,
    ``near_mae_mm``, ``near_rmse_mm``, ``iou``, ``encode_ms_p50``, ``decode_ms_p50``, ``states``.
    """
    from tqdm import tqdm

    ds = CAEDataset(data, split, noise_std=0.0)
    n = min(count, len(ds))
    if n == 0:
        raise ValueError(f"expected states in the {split!r} split of {data}, got none")
    grid = ds.grid()
    spacing = float(grid.spacing.max())
    if any(m.startswith("cae") for m in methods) and weights:
        import torch

        torch.set_num_threads(threads)
    encoders, skipped = make_methods(weights or {}, ds.grid_shape, ds.grid_bounds, methods)
    total = math.prod(ds.grid_shape)
    per: dict[str, list[dict[str, float]]] = {m: [] for m in encoders}
    times: dict[str, tuple[list[float], list[float]]] = {m: ([], []) for m in encoders}
    recon_keep: dict[str, dict[int, np.ndarray]] = {m: {} for m in encoders}
    segs = [int(ds.record(i)["segments"]) for i in range(n)]
    bar = tqdm(total=n * len(encoders), desc="fig. 12", unit="code", disable=not progress)
    try:
        for i in range(n):
            sdf = ds.clean(i)
            for name, enc in encoders.items():
                t0 = time.perf_counter()
                z = enc.encode(sdf)
                t1 = time.perf_counter()
                r = enc.decode(z)
                t2 = time.perf_counter()
                times[name][0].append((t1 - t0) * 1e3)
                times[name][1].append((t2 - t1) * 1e3)
                cut = getattr(enc, "truncation", None)  # a truncated CAE is measured on what it reconstructs
                per[name].append(reconstruction_metrics(sdf if cut is None else np.clip(sdf, -cut, cut), r, spacing))
                if i in keep:
                    recon_keep[name][i] = r
                bar.update(1)
    finally:
        bar.close()
    rows = []
    by_segments: dict[str, list[dict[str, Any]]] = {}
    for name, enc in encoders.items():
        m = per[name]
        cut = getattr(enc, "truncation", None)
        label = LABELS.get(name, name) + ("" if cut is None else f" (SDF clamped to +-{cut * 1e3:.0f} mm)")
        rows.append({"method": name, "label": label, "bottleneck": enc.size,
                     "truncation_mm": None if cut is None else cut * 1e3,
                     "compression_ratio": 100.0 * (1.0 - enc.size / total),
                     **{k: float(np.mean([r[k] for r in m])) for k in ("mse", "near_mae_mm", "near_rmse_mm", "iou")},
                     "encode_ms_p50": _p50(times[name][0]), "decode_ms_p50": _p50(times[name][1]), "states": n})
        bins: dict[str, list[dict[str, float]]] = {}
        for s, rec in zip(segs, m, strict=True):
            bins.setdefault(_segment_bin(s), []).append(rec)
        order = sorted(bins, key=lambda b: int(b.split("-")[0]))
        by_segments[name] = [{"segments": b, "states": len(bins[b]),
                              **{k: float(np.mean([r[k] for r in bins[b]])) for k in ("mse", "near_mae_mm", "iou")}}
                             for b in order]
    return {"data": str(data), "split": split, "states": n, "rows": rows, "skipped": skipped,
            "by_segments": by_segments, "recon": recon_keep, "segments": segs}


def format_table(result: Mapping[str, Any]) -> str:
    """The rows of :func:`compare` as a Markdown table, the skipped methods as notes below it."""
    head = ("| method | bottleneck | compression | MSE (m^2) | near-surface MAE (mm) | near-surface RMSE (mm) | "
            "solid IoU | encode p50 (ms) | decode p50 (ms) |")
    lines = [head, "|" + "---|" * 9]
    for r in result["rows"]:
        lines.append(f"| {r['label']} | {r['bottleneck']} | {r['compression_ratio']:.3f} % | {r['mse']:.3g} | "
                     f"{r['near_mae_mm']:.2f} | {r['near_rmse_mm']:.2f} | {r['iou']:.3f} | "
                     f"{r['encode_ms_p50']:.1f} | {r['decode_ms_p50']:.1f} |")
    for name, note in result.get("skipped", {}).items():
        lines.append(f"\n{LABELS.get(name, name)}: skipped -- {note}")
    lines.append(f"\n{result['states']} unseen states ({result['split']} split of {result['data']}); near the "
                 "surface: |true SDF| < 2 voxels; IoU of the solids SDF < 0.")
    return "\n".join(lines)


def format_by_segments(result: Mapping[str, Any]) -> str:
    """MSE and IoU per printed-segment bin, a column per method (Markdown)."""
    names = [r["method"] for r in result["rows"]]
    if not names:
        return ""
    bins = [b["segments"] for b in result["by_segments"][names[0]]]
    head = "| segments | states | " + " | ".join(f"{LABELS.get(n, n)} MSE / IoU" for n in names) + " |"
    lines = [head, "|" + "---|" * (2 + len(names))]
    for k, b in enumerate(bins):
        cells = [f"{result['by_segments'][n][k]['mse']:.3g} / {result['by_segments'][n][k]['iou']:.3f}"
                 for n in names]
        lines.append(f"| {b} | {result['by_segments'][names[0]][k]['states']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------- surfaces
class _Trilinear:
    """``f(x, y, z)``: minus the trilinear interpolation of ``sdf : grid.shape`` (positive inside, as
    ``Manifold.level_set`` wants), clamped to the grid."""

    def __init__(self, sdf: np.ndarray, grid: Grid) -> None:
        self.v = (-np.asarray(sdf, dtype=np.float64)).ravel().tolist()
        self.o = [float(c) for c in grid.bounds[0]]
        self.h = [float(c) for c in grid.spacing]
        self.n = grid.shape

    def __call__(self, x: float, y: float, z: float) -> float:
        (ox, oy, oz), (hx, hy, hz), (n0, n1, n2) = self.o, self.h, self.n
        fx, fy, fz = (x - ox) / hx, (y - oy) / hy, (z - oz) / hz
        i = min(max(int(fx), 0), n0 - 2)
        j = min(max(int(fy), 0), n1 - 2)
        k = min(max(int(fz), 0), n2 - 2)
        tx, ty, tz = min(max(fx - i, 0.0), 1.0), min(max(fy - j, 0.0), 1.0), min(max(fz - k, 0.0), 1.0)
        v, b = self.v, (i * n1 + j) * n2 + k
        b2 = b + n1 * n2
        c00 = v[b] + (v[b + 1] - v[b]) * tz
        c01 = v[b + n2] + (v[b + n2 + 1] - v[b + n2]) * tz
        c10 = v[b2] + (v[b2 + 1] - v[b2]) * tz
        c11 = v[b2 + n2] + (v[b2 + n2 + 1] - v[b2 + n2]) * tz
        c0 = c00 + (c01 - c00) * ty
        c1 = c10 + (c11 - c10) * ty
        return c0 + (c1 - c0) * tx


def surface_mesh(sdf: np.ndarray, grid: Grid, edge_voxels: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """The zero level set of ``sdf : grid.shape`` (marching tetrahedra, edges of about ``edge_voxels`` voxels):
    ``vertices : (n, 3)``, ``faces : (m, 3)`` (empty when nothing is inside)."""
    if not np.any(np.asarray(sdf) < 0):
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    bounds = [*map(float, grid.bounds[0]), *map(float, grid.bounds[1])]
    solid = m3d.Manifold.level_set(_Trilinear(sdf, grid), bounds, float(edge_voxels * grid.spacing.max()))
    if solid.is_empty():
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return from_manifold(solid)


def _view_box(sdf: np.ndarray, grid: Grid, pad_voxels: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)``, each ``(3,)``: the box around the solid of ``sdf : grid.shape`` (SDF < 0) plus ``pad_voxels``,
    within the grid, as a cube on its larger sides (the whole grid when nothing is inside)."""
    inside = np.argwhere(np.asarray(sdf) < 0)
    b = grid.bounds
    if not len(inside):
        return b[0].copy(), b[1].copy()
    h = grid.spacing
    lo = np.maximum(b[0] + inside.min(axis=0) * h - pad_voxels * h, b[0])
    hi = np.minimum(b[0] + inside.max(axis=0) * h + pad_voxels * h, b[1])
    side = float((hi - lo)[:2].max())
    mid = 0.5 * (lo[:2] + hi[:2])
    lo[:2], hi[:2] = mid - side / 2, mid + side / 2
    return lo, hi


def render_figure(inputs: Sequence[np.ndarray], recons: Mapping[str, Sequence[np.ndarray]], grid: Grid,
                  out: Path | str, *, titles: Sequence[str] | None = None, edge_voxels: float = 1.5,
                  panel_size: float = 2.6) -> Path:
    """A PNG: a row per state (``inputs[i] : grid.shape``), the input's surface (white) and each method's
    reconstruction (``recons[name][i]``, blue) side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    cols = ["input", *recons]
    fig = plt.figure(figsize=(panel_size * len(cols), panel_size * len(inputs)))
    light = np.array([0.35, -0.55, 0.75])
    light /= np.linalg.norm(light)
    for r, sdf in enumerate(inputs):
        lo, hi = _view_box(sdf, grid)
        for c, name in enumerate(cols):
            ax = fig.add_subplot(len(inputs), len(cols), r * len(cols) + c + 1, projection="3d")
            grid_sdf = sdf if name == "input" else recons[name][r]
            v, f = surface_mesh(grid_sdf, grid, edge_voxels)
            color = np.array([0.95, 0.95, 0.93]) if name == "input" else np.array([0.25, 0.45, 0.9])
            if len(f):
                tri = v[f]
                nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
                nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
                shade = 0.3 + 0.7 * np.clip(nrm @ light, 0.0, 1.0)
                pc = Poly3DCollection(tri, facecolors=np.clip(color[None] * shade[:, None], 0, 1), edgecolors="none")
                ax.add_collection3d(pc)
            else:
                ax.text2D(0.5, 0.5, "empty", transform=ax.transAxes, ha="center")
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_zlim(lo[2], hi[2])
            ax.set_box_aspect(tuple(hi - lo))
            ax.view_init(elev=25, azim=-60)
            ax.set_axis_off()
            ax.set_facecolor((0.55, 0.55, 0.58))
            label = LABELS.get(name, name)
            if titles is not None and c == 0:
                label = f"{label}: {titles[r]}"
            ax.set_title(label, fontsize=8)
    fig.patch.set_facecolor((0.55, 0.55, 0.58))
    fig.tight_layout()
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def pick_states(segments: Sequence[int], k: int) -> list[int]:
    """``k`` state indices spread over the segment counts (the most segments first, then evenly down)."""
    if k <= 0 or not segments:
        return []
    order = sorted(range(len(segments)), key=lambda i: (-segments[i], i))
    picks = [order[round(j * (len(order) - 1) / max(k - 1, 1))] for j in range(min(k, len(order)))]
    return list(dict.fromkeys(picks))


def run_eval(data: Path | str, out_dir: Path | str, *, weights: Mapping[str, Path | str | None] | None = None,
             count: int = 50, pictures: int = 2, edge_voxels: float = 1.5, threads: int = 1,
             progress: bool = True) -> dict[str, Any]:
    """:func:`compare` and :func:`render_figure` into ``out_dir``: ``fig12.md`` (the tables), ``fig12.json``
    (the figures) and ``fig12.png`` (``pictures`` states; 0: none). Returns the JSON-ready result."""
    ds = CAEDataset(data, "val", noise_std=0.0)
    n = min(count, len(ds))
    segs = [int(ds.record(i)["segments"]) for i in range(n)]
    keep = pick_states(segs, pictures)
    result = compare(data, weights=weights, count=count, threads=threads, progress=progress, keep=keep)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    text = format_table(result) + "\n\nPer printed segment count (MSE m^2 / solid IoU):\n\n" + \
        format_by_segments(result) + "\n"
    (out / "fig12.md").write_text(text)
    png = None
    if keep:
        recons = {name: [result["recon"][name][i] for i in keep] for name in result["recon"]}
        titles = [f"{segs[i]} segments" for i in keep]
        png = render_figure([ds.clean(i) for i in keep], recons, ds.grid(), out / "fig12.png", titles=titles,
                            edge_voxels=edge_voxels)
    public = {k: v for k, v in result.items() if k != "recon"}
    public.update(table=text, picture=None if png is None else str(png), picture_states=keep,
                  weights={k: None if v is None else str(v) for k, v in (weights or {}).items()})
    (out / "fig12.json").write_text(json.dumps(public, indent=1))
    return public


# ------------------------------------------------------------------------------------------------- encode
def load_state_sdf(path: Path | str, cfg: PrintingConfig | None = None) -> np.ndarray:
    """A state's SDF on the scene's grid (``cfg``'s play volume, the default config's unless given): an ``.npy``
    of the grid's shape as it is, or a closed mesh file (STL, OBJ, PLY, GLB, ... in the scene's world frame,
    metres; read by trimesh) through :func:`simulation.state.data.state_sdf`. ``grid.shape`` float32."""
    p = Path(path)
    grid = play_volume_grid(cfg or PrintingConfig(encoder="none"))
    if p.suffix.lower() == ".npy":
        a = np.load(p)
        if a.shape != grid.shape:
            raise ValueError(f"{p}: expected an SDF of shape {list(grid.shape)} (the scene's grid), got "
                             f"{list(a.shape)}")
        return np.asarray(a, dtype=np.float32)
    import trimesh

    mesh = trimesh.load(p, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{p}: expected a mesh file with triangles, got none")
    if not mesh.is_watertight:
        logger.warning("%s is not watertight: its SDF's sign may be wrong", p)
    return state_sdf(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64), grid)


def encode_file(path: Path | str, encoder: str = "cae144", weights: Path | str | None = None,
                cfg: PrintingConfig | None = None) -> dict[str, Any]:
    """A state file (see :func:`load_state_sdf`) -> the encoder's wire form (``{"encoder", "shape", "dtype",
    "values"}``, :func:`simulation.state.encoders.from_wire` reads it) plus ``"source"`` and ``"grid"``."""
    c = cfg or PrintingConfig(encoder="none")
    grid = play_volume_grid(c)
    sdf = load_state_sdf(path, c)
    enc = make_encoder(encoder, grid.shape, weights, grid_bounds=grid.bounds)
    t0 = time.perf_counter()
    z = enc.encode(sdf)
    wire = enc.to_wire(z)
    wire.update(source=str(path), grid={"shape": list(grid.shape), "bounds": grid.bounds.tolist()},
                encode_ms=round((time.perf_counter() - t0) * 1e3, 3), describe=enc.describe())
    return wire
