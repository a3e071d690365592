"""Does a read-only query change what a later print builds? The printing scene's ``collision_check`` and ``plan``
commands (what ``deepbuilder execute`` calls before every act) must not: a dry run of a design would otherwise
build another structure than its plan.

Per seed, one play of uniform random structure-relative actions is played twice from the same reset: as it is,
and with a ``collision_check`` and a ``plan`` of each action's pose before its act. Printed: per seed the segments
of both plays and the first action whose reward, printability or collision differs (none: the plays are equal).

    .venv/bin/python bench/printing_call_order.py [--seeds 6] [--actions 14]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym

import agent.envs  # noqa: F401  (registers the ids)

CONFIG = {"encoder": "heights16", "action_mode": "pose", "pose_height": "structure"}


def play(actions: np.ndarray, queries: bool, folder: Path) -> tuple[list[tuple[Any, ...]], int]:
    """The outcome of every act and the segments at the end (reset seed 5, the same start every time)."""
    env = gym.make("deepbuilder/PrintingLocal-v0", config=CONFIG, session_dir=str(folder)).unwrapped
    try:
        env.reset(seed=5)
        out = []
        for a in actions:
            if queries:
                env.backend.call("collision_check", {"action": a.tolist()})
                env.backend.call("plan", {"action": a.tolist()})
            _, r, _, truncated, info = env.step(a)
            out.append((round(float(r), 9), info.get("printable"), info.get("collision"),
                        info.get("printability_reason")))
            if truncated:
                break
        return out, len(env.backend.call("state", {})["segments"])
    finally:
        env.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--actions", type=int, default=14)
    args = ap.parse_args()
    t0 = time.perf_counter()
    differ = 0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(1, args.seeds + 1):
            actions = np.random.default_rng(seed).uniform(-1, 1, size=(args.actions, 7)).astype(np.float32)
            plain, n_plain = play(actions, False, Path(tmp) / f"p{seed}")
            queried, n_queried = play(actions, True, Path(tmp) / f"q{seed}")
            first = next((k for k, (x, y) in enumerate(zip(plain, queried, strict=True)) if x != y), None)
            differ += first is not None
            print(f"seed {seed}: segments {n_plain} / {n_queried} (plain / with queries), first differing action: "
                  f"{'none' if first is None else first}")
    print(f"\n{differ} of {args.seeds} plays differ; {time.perf_counter() - t0:.0f} s; command: .venv/bin/python "
          f"bench/printing_call_order.py --seeds {args.seeds} --actions {args.actions}")


if __name__ == "__main__":
    main()
