"""Soak the ``printing`` scene with the plays a learner makes, and count what should never happen.

A learner's plays are not uniform: late in training its actions scatter narrowly about a preferred pose, so that
it prints on the same spot again and again (columns, slivers of candidates sunk into what they stand on). This
script plays seeded 30-action episodes in-process with the scene's defaults (``ninjaflex``, permission to seed)
and the chosen action mode, two ways:

- ``random``: uniform random actions in [-1, 1]^7;
- ``scatter``: each episode a random centre in [-1, 1]^7, every action the centre plus Gaussian noise (``--noise``,
  clipped), as a trained policy's exploration does.

After every act it checks: the scene's health check (the structure's bounds), every printed segment's links in the
deformation (a segment linked to nothing falls freely), how far a segment moved (``displacement_max``) and the
lowest point of any segment. It prints the counts per way and the first offending plays (seed and actions, to
replay them). Found with it: slivers that linked to nothing and fell through the table (fixed in 43347c6).

    .venv/bin/python bench/printing_soak.py [--episodes 150] [--noise 0.15] [--mode structure|pose|joints]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.cli import ACTIONS
from simulation.worker.scenes.printing import ActArgs, PrintingConfig, PrintingScene, ResetArgs

#: a segment that moved more than this (m) counts as fallen
FALL = 0.05


def soak(scene: PrintingScene, way: str, episodes: int, noise: float, seed: int) -> dict[str, Any]:
    """Play ``episodes`` seeded episodes of ``way`` (``random`` or ``scatter``); the counts and offending plays."""
    rng = np.random.default_rng(seed)
    counts = {"episodes": 0, "acts": 0, "prints": 0, "unhealthy": 0, "unlinked": 0, "fallen": 0}
    lowest, worst_move = 0.0, 0.0
    offending: list[dict[str, Any]] = []
    for ep in range(episodes):
        reset_seed = seed * 100_000 + ep
        scene.reset(ResetArgs(seed=reset_seed))
        centre = rng.uniform(-1.0, 1.0, 7)
        acts: list[list[float]] = []
        for _ in range(30):
            a = rng.uniform(-1.0, 1.0, 7) if way == "random" else np.clip(centre + noise * rng.standard_normal(7),
                                                                          -1.0, 1.0)
            acts.append([round(float(v), 4) for v in a])
            info = scene.act(ActArgs(action=acts[-1]))
            counts["acts"] += 1
            counts["prints"] += int(bool(info["printable"]))
            st = scene.structure
            unlinked = sum(1 for g in st.segments if st.system.links(g.cluster) == 0)
            health = scene.check_health()
            move = float(info["displacement_max"])
            worst_move = max(worst_move, move)
            lowest = min([lowest] + [float(np.asarray(g.now.bounding_box())[2]) for g in st.segments])
            bad = {"unhealthy": health is not None, "unlinked": unlinked > 0, "fallen": move > FALL}
            if any(bad.values()):
                for k, v in bad.items():
                    counts[k] += int(v)
                if len(offending) < 3:
                    offending.append({"reset_seed": reset_seed, "health": health, "actions": acts})
                break  # one count per play: the rest of it would only repeat the fault
        counts["episodes"] += 1
    return {**counts, "lowest_segment_z_m": lowest, "largest_displacement_m": worst_move, "offending": offending}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=150, help="plays per way")
    ap.add_argument("--noise", type=float, default=0.15, help="scatter: the noise's standard deviation")
    ap.add_argument("--mode", choices=sorted(ACTIONS), default="structure", help="the action parameterisation")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    cfg = PrintingConfig(encoder="none", **ACTIONS[args.mode])  # type: ignore[arg-type]
    print(f"command: .venv/bin/python bench/printing_soak.py --episodes {args.episodes} --noise {args.noise} "
          f"--mode {args.mode} --seed {args.seed}")
    with tempfile.TemporaryDirectory() as tmp:
        scene = PrintingScene(cfg, Path(tmp))
        for way in ("random", "scatter"):
            t0 = time.perf_counter()
            out = soak(scene, way, args.episodes, args.noise, args.seed)
            offending = out.pop("offending")
            print(f"{way:8s} {json.dumps(out)}  ({time.perf_counter() - t0:.0f} s)")
            for o in offending:
                print(f"  offending play: {json.dumps(o)}")
        scene.close()


if __name__ == "__main__":
    main()
