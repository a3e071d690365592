"""The printing scene's SDF for an encoder that reads it truncated (issue 34): the band alone vs the whole SDF.

Two kinds of state sequences: the columns that ``bench/printing_http.py`` prints (``--prints`` printable actions in
the scene, in-process, the scene's defaults: ``ninjaflex``), and states grown as the scene grows them
(:func:`bench.sdf_incremental.grown_meshes`, ``--segments`` prints, ``rigid`` and ``ninjaflex``). After each print, in
the same process and alternating, each ``--repeat`` times on copies of the previous state (p50), in wall time and CPU
time of the process: the whole SDF updated (the scene's path for ``cp4``), the truncated SDF updated (the path for
``cae144``, truncated at 3 voxels as its weights file says) and the truncated SDF computed whole. Against the whole SDF
clamped alike (computed whole): voxels that differ and, at those, the exact distance clamped against each.

Run: .venv/bin/python bench/sdf_truncated.py [--prints 40] [--seeds 2] [--segments 30] [--repeat 3]
"""

from __future__ import annotations

import argparse
import copy
import functools
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from sdf_incremental import grown_meshes  # noqa: E402

from geometry_service.lib.sdf import exact_signed_distance, mesh_sdf_grid  # noqa: E402
from geometry_service.lib.sdf_incremental import IncrementalSDF  # noqa: E402
from simulation.state.grid import StateSDF, play_volume_grid  # noqa: E402
from simulation.worker.scenes.printing_spec import PrintingConfig  # noqa: E402

Mesh = tuple[np.ndarray, np.ndarray]


def column_meshes(prints: int) -> list[Mesh]:
    """The state meshes the scene hands its SDF in ``bench/printing_http.py``'s columns (resets included)."""
    from printing_http import columns
    from printing_stages import InProcess

    from simulation.worker.scenes.printing import PrintingScene

    meshes: list[Mesh] = []
    call = StateSDF.__call__

    def recording(self: StateSDF, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        meshes.append((np.array(vertices), np.array(faces)))
        return call(self, vertices, faces)

    StateSDF.__call__ = recording  # type: ignore[method-assign]
    cfg = PrintingConfig(encoder="cp4")  # type: ignore[arg-type]
    scene = PrintingScene(cfg, Path(tempfile.mkdtemp()))
    try:
        columns(InProcess(scene), cfg, prints, 0)  # type: ignore[arg-type]
    finally:
        StateSDF.__call__ = call  # type: ignore[method-assign]
        scene.close()
    return meshes


def timed(make: Callable[[], IncrementalSDF], v: np.ndarray, f: np.ndarray, whole: bool, repeat: int
          ) -> tuple[float, float]:
    """p50 wall and CPU seconds of ``make().update(v, f)`` (``full`` with ``whole``) over ``repeat`` calls, ``make``
    (a copy of the last state) outside the timing."""
    wall, cpu = [], []
    for _ in range(repeat):
        inc = make()
        t0, c0 = time.perf_counter(), time.process_time()
        if whole:
            inc.full(v, f)
        else:
            inc.update(v, f)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return float(np.median(wall)), float(np.median(cpu))


def run(name: str, meshes: list[Mesh], repeat: int, t: float) -> None:
    grid = play_volume_grid(PrintingConfig())
    pts = grid.points()
    ft = np.float32(t)
    whole, trunc = IncrementalSDF(grid), IncrementalSDF(grid, truncation=t)
    whole.full(*meshes[0])
    trunc.full(*meshes[0])
    rows: dict[str, list[float]] = {k: [] for k in ("whole_w", "whole_c", "trunc_w", "trunc_c", "full_w", "full_c")}
    paths: dict[str, int] = {}
    differ: list[int] = []
    err_t = err_w = 0.0
    for v, f in meshes[1:]:
        for key, last, full in (("whole", whole, False), ("trunc", trunc, False), ("full", trunc, True)):
            w, c = timed(functools.partial(copy.deepcopy, last), v, f, full, repeat)
            rows[key + "_w"].append(w)
            rows[key + "_c"].append(c)
        whole.update(v, f)
        got = trunc.update(v, f)
        paths[str(trunc.stats["path"])] = paths.get(str(trunc.stats["path"]), 0) + 1
        want = np.clip(mesh_sdf_grid(v, f, grid).astype(np.float32), -ft, ft)
        idx = np.flatnonzero(got.ravel() != want.ravel())
        differ.append(len(idx))
        if len(idx):
            exact = np.clip(exact_signed_distance(pts[idx], v, f), -t, t)
            err_t = max(err_t, float(np.abs(got.ravel()[idx] - exact).max()))
            err_w = max(err_w, float(np.abs(want.ravel()[idx] - exact).max()))
    ms = {k: np.array(a) * 1e3 for k, a in rows.items()}
    print(f"{name}: {len(meshes) - 1} prints, {np.median([len(f) for _, f in meshes]):.0f} triangles p50, "
          f"the truncated update's paths {paths}")
    for label, key in (("whole SDF updated (cp4)", "whole"), ("truncated updated (cae144)", "trunc"),
                       ("truncated computed whole", "full")):
        w, c = ms[key + "_w"], ms[key + "_c"]
        print(f"  {label:28s} wall p50 {np.median(w):6.2f} ms (p90 {np.percentile(w, 90):6.2f})   CPU p50 "
              f"{np.median(c):6.2f} ms (p90 {np.percentile(c, 90):6.2f})")
    print(f"  truncated vs the whole SDF clamped: voxels differing p50 {np.median(differ):.0f} (max {max(differ)}) "
          f"of {pts.shape[0]}; there, vs the exact distance clamped: truncated err max {err_t * 1e3:.2e} mm, whole "
          f"SDF's {err_w * 1e3:.3f} mm")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--prints", type=int, default=40)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--segments", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    t = 3 * float(play_volume_grid(PrintingConfig()).spacing.max())  # the shipped CAE-144's truncation
    run("columns of bench/printing_http.py (ninjaflex)", column_meshes(args.prints), args.repeat, t)
    for material in ("rigid", "ninjaflex"):
        meshes: list[Mesh] = []
        for seed in range(args.seeds):
            meshes += grown_meshes(material, seed, args.segments)
        run(f"grown states ({material}, {args.seeds} x {args.segments} prints)", meshes, args.repeat, t)
    print(f"command: .venv/bin/python bench/sdf_truncated.py --prints {args.prints} --seeds {args.seeds} "
          f"--segments {args.segments} --repeat {args.repeat}")


if __name__ == "__main__":
    main()
