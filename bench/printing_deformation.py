"""Shape-matching deformation of case study B: ms per iteration and per settle, numpy against C, and rest counts.

Builds random 30-segment stacks as a printing episode does (3 random blocks, random supported candidates, each
printed on the state as deformed so far, particles 10 mm apart, links 15 mm), then times ``settle()`` (50
iterations) from the state just after the 1st, 10th and 30th attach, on the numpy reference and the C kernel,
and checks that both end at the same positions. Then the presets on a 90 mm cube cantilevered half off a 90 mm
block, and the iterations to rest after every attach over ``--seeds`` stacks, with and without the bond floor.

Run: .venv/bin/python bench/printing_deformation.py [--repeat 5] [--seeds 6]
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
import time
from pathlib import Path

import manifold3d as m3d
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geometry_service.lib.booleans import PrintState  # noqa: E402
from geometry_service.lib.printability import evaluate  # noqa: E402
from geometry_service.lib.scenarios import random_blocks, random_supported_candidate  # noqa: E402
from simulation.sim import native  # noqa: E402
from simulation.sim.deformation import (  # noqa: E402
    MATERIALS,
    ClusterSystem,
    Material,
    SettleResult,
    particles_in_box,
    particles_in_solid,
)

SPACING = 0.01
LINK = 0.015
CUBE = (0.09, 0.09, 0.09)


def stack(material: Material, seed: int, segments: int = 30,
          keep: tuple[int, ...] = ()) -> tuple[ClusterSystem, list[SettleResult], dict[int, ClusterSystem]]:
    """A random stack; copies of the system just after attaching segment k (1-based) for k in ``keep``."""
    rng = np.random.default_rng(seed)
    state = random_blocks(rng, 3)
    blocks = state.solid
    sys_ = ClusterSystem(material)
    for b in state.boxes:
        sys_.add_fixed(particles_in_box(b.size, b.frame, SPACING))
    solids: list[m3d.Manifold] = []
    ids: list[int] = []
    results: list[SettleResult] = []
    kept: dict[int, ClusterSystem] = {}
    for _ in range(50 * segments):
        if len(solids) == segments:
            break
        result = evaluate(state.solid, random_supported_candidate(rng, state))
        if not result.printable:
            continue
        solids.append(result.addition_world())
        ids.append(sys_.add_segment(particles_in_solid(solids[-1], SPACING), link_distance=LINK))
        if len(ids) in keep:
            kept[len(ids)] = copy.deepcopy(sys_)
        results.append(sys_.settle())
        moved = [s.transform(sys_.transform(i)[:3, :]) for s, i in zip(solids, ids, strict=True)]
        state = PrintState(m3d.Manifold.batch_boolean([blocks, *moved], m3d.OpType.Add))
    return sys_, results, kept


def time_settle(base: ClusterSystem, use_c: bool, repeat: int) -> tuple[float, np.ndarray]:
    ts = []
    out = base
    for _ in range(repeat):
        trial = copy.deepcopy(base)
        trial.native = use_c
        t0 = time.perf_counter()
        trial.settle()
        ts.append(time.perf_counter() - t0)
        out = trial
    return float(np.median(ts)) * 1e3, out.positions


def cantilever(material: Material, offset: float) -> tuple[float, float, float, int | None]:
    sys_ = ClusterSystem(material)
    f = np.eye(4)
    f[2, 3] = 0.045
    sys_.add_fixed(particles_in_box(CUBE, f, SPACING))
    f[:3, 3] = [offset, 0.0, 0.135]
    seg = sys_.add_segment(particles_in_box(CUBE, f, SPACING), link_distance=LINK)
    res = sys_.settle()
    d, angle = sys_.displacement(seg)
    drop = float((sys_.rest_positions[:, 2] - sys_.positions[:, 2]).max())
    return d, drop, angle, res.rest_iteration


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=6)
    args = ap.parse_args()
    ninjaflex = MATERIALS["ninjaflex"]
    print(f"C kernel: {'built' if native.load() is not None else 'NOT available (numpy only)'}; "
          f"particles {SPACING * 1e3:.0f} mm apart, links {LINK * 1e3:.0f} mm, 50 iterations per settle, ninjaflex")

    _, _, kept = stack(ninjaflex, seed=1, keep=(1, 10, 30))
    for k, base in kept.items():
        n, members = len(base.positions), int(base._s.off[-1])
        c_ms, c_pos = time_settle(base, True, args.repeat) if native.load() is not None else (float("nan"), None)
        np_ms, np_pos = time_settle(base, False, max(1, args.repeat // 2))
        diff = f"{np.abs(c_pos - np_pos).max():.1e} m" if c_pos is not None else "-"
        print(f"{k:2d} segments ({n:5d} particles, {members:5d} members): numpy {np_ms / 50:7.3f} ms/iteration "
              f"{np_ms:8.1f} ms/settle | C {c_ms / 50:7.3f} ms/iteration {c_ms:7.2f} ms/settle | "
              f"x{np_ms / c_ms:5.0f} | max |numpy - C| {diff}")

    for name, mat in MATERIALS.items():
        d, drop, angle, rest = cantilever(mat, 0.045)
        d_on, _, _, rest_on = cantilever(mat, 0.0)
        print(f"{name:10s} cantilever: centre {d * 1e3:6.2f} mm, free edge down {drop * 1e3:6.2f} mm, "
              f"{np.degrees(angle):5.2f} deg, rest after {rest} iterations | fully supported: {d_on * 1e3:5.2f} mm, "
              f"rest after {rest_on}")

    for label, mat in (("ninjaflex", ninjaflex), ("ninjaflex, min_bond 0", dataclasses.replace(ninjaflex, min_bond=0))):
        rows = []
        for seed in range(1, args.seeds + 1):
            sys_, results, _ = stack(mat, seed)
            moved, _ = sys_.displacements()
            rests = [99 if r.rest_iteration is None else r.rest_iteration for r in results]
            rows.append(f"seed {seed}: {sum(r < 99 for r in rests)}/30 rested, worst "
                        f"{max(rests) if max(rests) < 99 else '-'}, median {np.median(rests):.0f}, "
                        f"disp mean {moved.mean() * 1e3:.1f} max {moved.max() * 1e3:.1f} mm")
        print(f"{label}:\n  " + "\n  ".join(rows))
    print(f"command: .venv/bin/python bench/printing_deformation.py --repeat {args.repeat} --seeds {args.seeds}")


if __name__ == "__main__":
    main()
