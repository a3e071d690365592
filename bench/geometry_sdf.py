"""SDF 64^3 of a 30-segment state: the options measured, against an exact reference (target <= 60 ms, <= 2 mm).

Options: the library's mesh path (C kernel: exact band + closest-triangle sweeps + ray parity), its numpy
fallback, the analytic minimum of oriented-box SDFs (the state's boxes: blocks and candidate boxes), and
trimesh's signed_distance on a sample (extrapolated). Reference: every sampled point against every triangle.

Run: .venv/bin/python bench/geometry_sdf.py [--repeat 20] [--sample 20000]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geometry_service.lib import native  # noqa: E402
from geometry_service.lib.scenarios import grow_state  # noqa: E402
from geometry_service.lib.sdf import (  # noqa: E402
    _RAY_JITTER,
    Grid,
    boxes_sdf_grid,
    exact_signed_distance,
    mesh_sdf_grid,
)
from geometry_service.lib.tolerances import SDF_BAND_VOXELS, SDF_SWEEP_ROUNDS  # noqa: E402


def timed(fn: Callable[[], np.ndarray], repeat: int) -> tuple[float, np.ndarray]:
    out = fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) * 1e3, out


def stages(v: np.ndarray, f: np.ndarray, grid: Grid, repeat: int) -> None:
    """Where the C kernel's time goes: the exact band, the closest-triangle sweeps, the parity sign, the rest
    (numpy: square roots and signs; the triangle records count in the band), p50 of ``repeat`` runs each (the
    stage times :func:`native.signed_grid` reports)."""
    tri = np.asarray(v, dtype=np.float64)[np.asarray(f)]
    band = float(SDF_BAND_VOXELS * grid.spacing.max())
    split: dict[str, list[float]] = {"band": [], "sweep": [], "parity": [], "total": []}
    for _ in range(repeat):
        t: dict[str, float] = {}
        native.signed_grid(tri, grid.bounds[0], grid.spacing, grid.shape, band, _RAY_JITTER, SDF_SWEEP_ROUNDS,
                           timings=t)
        for key in split:
            split[key].append(t[key] * 1e3)
    med = {k: float(np.median(x)) for k, x in split.items()}
    rest = med["total"] - med["band"] - med["sweep"] - med["parity"]
    print(f"  C kernel split, p50 ms: band {med['band']:.1f}, sweeps {med['sweep']:.1f}, parity {med['parity']:.1f}, "
          f"rest {rest:.1f} (of {med['total']:.1f})")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--sample", type=int, default=20000)
    args = ap.parse_args()
    state = grow_state(np.random.default_rng(1), segments=30)
    v, f = state.mesh()
    lo, hi = np.asarray(state.solid.bounding_box()).reshape(2, 3)
    grid = Grid(np.stack([lo - 0.05, hi + 0.05]), (64, 64, 64))
    print(f"state: {len(f)} triangles; grid 64^3 over {np.round(hi - lo + 0.1, 3).tolist()} m, "
          f"spacing {np.round(grid.spacing * 1e3, 2).tolist()} mm")
    pick = np.random.default_rng(0).choice(64**3, args.sample, replace=False)
    t0 = time.perf_counter()
    ref = exact_signed_distance(grid.points()[pick], v, f)
    t_ref = (time.perf_counter() - t0) * 64**3 / args.sample
    print(f"reference (every point against every triangle): {t_ref:.1f} s for 64^3 (extrapolated from "
          f"{args.sample} sampled points, which serve as the reference below)")

    def report(name: str, ms: float, values: np.ndarray) -> None:
        err = np.abs(values.ravel()[pick] - ref)
        sign = int(np.sum((values.ravel()[pick] < 0) != (ref < 0)))
        print(f"{name:48s} p50 {ms:8.1f} ms   max err {err.max() * 1e3:7.3f} mm   mean err "
              f"{err.mean() * 1e3:7.4f} mm   sign errors {sign}")

    if native.load() is not None:
        report("mesh, C kernel (default)", *timed(lambda: mesh_sdf_grid(v, f, grid), args.repeat))
        stages(v, f, grid, args.repeat)
    report("mesh, numpy fallback", *timed(lambda: mesh_sdf_grid(v, f, grid, native=False), max(3, args.repeat // 5)))
    sizes = np.array([b.size for b in state.boxes])
    frames = np.array([b.frame for b in state.boxes])
    report("analytic min of 33 box SDFs (bounds only)", *timed(lambda: boxes_sdf_grid(sizes, frames, grid),
                                                                 max(3, args.repeat // 5)))
    try:
        import trimesh

        mesh = trimesh.Trimesh(v, f, process=False)
        few = grid.points()[pick[:2000]]
        t0 = time.perf_counter()
        trimesh.proximity.signed_distance(mesh, few)
        t_tm = (time.perf_counter() - t0) * 64**3 / 2000
        print(f"trimesh signed_distance: {t_tm:.1f} s for 64^3 (extrapolated from 2000 points)")
    except Exception as exc:  # trimesh needs rtree for this; report and go on
        print(f"trimesh signed_distance not measured: {exc}")
    print(f"command: .venv/bin/python bench/geometry_sdf.py --repeat {args.repeat} --sample {args.sample}")


if __name__ == "__main__":
    main()
