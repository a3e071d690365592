"""Tool-path failure rate on printable random candidates (target < 0.5 %; the paper's script: about 5 %).

A failure is a printable candidate whose tool path cannot be made, or whose path breaks an invariant: no
extruding move, a waypoint outside the segment (exact distance) or off its layer plane.

Run: .venv/bin/python bench/geometry_toolpath.py [--states 10] [--per-state 200]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from geometry_service.errors import NotPrintable  # noqa: E402
from geometry_service.lib.candidate import invert, to_frame  # noqa: E402
from geometry_service.lib.mesh import from_manifold  # noqa: E402
from geometry_service.lib.printability import evaluate  # noqa: E402
from geometry_service.lib.scenarios import grow_state, random_supported_candidate  # noqa: E402
from geometry_service.lib.sdf import exact_signed_distance  # noqa: E402
from geometry_service.lib.toolpath import plan  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=10)
    ap.add_argument("--per-state", type=int, default=200)
    args = ap.parse_args()
    rng = np.random.default_rng(5)
    tried = printable = failures = 0
    reasons: dict[str, int] = {}
    started = time.perf_counter()
    for s in range(args.states):
        state = grow_state(np.random.default_rng(100 + s), segments=int(rng.integers(0, 30)))
        for _ in range(args.per_state):
            tried += 1
            r = evaluate(state.solid, random_supported_candidate(rng, state, max_tilt=math.radians(50)))
            reasons[r.reason] = reasons.get(r.reason, 0) + 1
            if not r.printable:
                continue
            printable += 1
            try:
                path = plan(r)
            except NotPrintable:
                failures += 1
                continue
            seg = r.segment_world()
            assert seg is not None
            on = path.layer >= 0
            local = to_frame(path.positions, invert(path.layer_frame))
            off_plane = np.abs(local[on, 2] - path.layer_heights[path.layer[on]]).max() > 1e-9
            outside = exact_signed_distance(path.positions[on], *from_manifold(seg)).max() > 1e-7
            if off_plane or outside or not path.extrude.any():
                failures += 1
    elapsed = time.perf_counter() - started
    rate = failures / max(1, printable)
    print(f"{tried} random supported candidates on {args.states} grown states: outcomes {reasons}")
    print(f"tool-path failures: {failures} of {printable} printable = {100 * rate:.3f} % ({elapsed:.0f} s)")
    print(f"command: .venv/bin/python bench/geometry_toolpath.py --states {args.states} --per-state {args.per_state}")


if __name__ == "__main__":
    main()
