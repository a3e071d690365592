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
    (numpy: the sphere bounds, square roots and signs), p50 of ``repeat`` runs each."""
    lib = native.load()
    assert lib is not None
    tri = np.ascontiguousarray(np.asarray(v, dtype=np.float64)[np.asarray(f)])
    n, h, o = int(np.prod(grid.shape)), grid.spacing, grid.bounds[0]
    band = float(SDF_BAND_VOXELS * h.max())
    t, s = tri.reshape(-1), np.asarray(grid.shape, dtype=np.int64)
    split: dict[str, list[float]] = {"band": [], "sweep": [], "parity": [], "total": []}
    for _ in range(repeat):
        t0 = time.perf_counter()
        d2, best = np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
        lib.sdf_band(t, len(tri), o, h, s, band, d2, best)
        t1 = time.perf_counter()
        centre = tri.mean(axis=1)
        radius = np.linalg.norm(tri - centre[:, None, :], axis=2).max(axis=1)
        sph = np.ascontiguousarray(np.column_stack([centre, radius])).reshape(-1)
        t2 = time.perf_counter()
        lib.sdf_sweep(t, sph, o, h, s, SDF_SWEEP_ROUNDS, 0, band, d2, best)
        t3 = time.perf_counter()
        counts, inside = np.zeros(int(s[0] * s[1] * (s[2] + 1)), dtype=np.int32), np.zeros(n, dtype=np.uint8)
        lib.sdf_parity(t, len(tri), o, h, s, _RAY_JITTER[0], _RAY_JITTER[1], counts, inside)
        t4 = time.perf_counter()
        dist = np.sqrt(d2)
        np.where(inside.astype(bool), -dist, dist)
        t5 = time.perf_counter()
        for key, dt in (("band", t1 - t0), ("sweep", t3 - t2), ("parity", t4 - t3), ("total", t5 - t0)):
            split[key].append(dt * 1e3)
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
