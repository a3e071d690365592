"""Learner speed: SB3 vs SBX (JAX) in real case A training runs, side by side on this machine (issue 14).

Each learner trains a fresh run with the paper's settings (``agent.train``, in-process scene
``deepbuilder/BlockStackingLocal-v0``, one session, same seed) for ``--plays`` plays (SAC; ``--td3-plays`` for
TD3, whose first update comes after 800 actions). Measured inside the run:

* env: time in the vector env's ``step_wait``/``reset`` (the scene: check, plan, drop, measure, the reward);
* learner: time in the algorithm's ``train()`` calls (sampling the replay buffer and the gradient steps);
  sbx's first call includes the jit compilation, reported apart (``compile_s``);
* other: the rest of the run's wall time: the collection loop per action (the policy's action, SB3's
  bookkeeping, callbacks; ``loop_ms_per_action``, steady state between two steps) and one-time costs
  (sessions, model, first actions with the jit of sbx's policy, final checkpoint; ``one_time_s``).

Gradient steps per second are those of the ``train()`` calls after the first (steady state); actions per
second are the run's actions over its wall time. The projection of a 3000-play SAC run (60,000 actions) is
``60000 * (env + loop per action + 1 / steady gradient steps per second) + compile_s + one_time_s``.

    .venv/bin/python bench/learner_speed.py --plays 30 --td3-plays 80 --repeat 2
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agent_common import command_line, machine
from stable_baselines3.common.vec_env import DummyVecEnv

from agent import learners
from agent.train import TrainConfig, train

ENV = "deepbuilder/BlockStackingLocal-v0"
PAPER_PLAYS = 3000


class Clock:
    """Accumulates the seconds spent in patched methods while a run is measured."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.env_s = 0.0
        self.train_calls: list[tuple[int, float]] = []  # (gradient steps, seconds)
        self.steps: list[tuple[float, float]] = []  # (start, end) of every step_wait
        self.train_after_step: set[int] = set()  # steps followed by a train() call

    def loop_gaps(self, warmup: int = 5) -> list[float]:
        """Seconds between one step's end and the next one's start, outside ``train()`` and after a warm-up:
        the collection loop's own cost per action (the policy's action, SB3's bookkeeping, callbacks)."""
        return [
            self.steps[i + 1][0] - self.steps[i][1]
            for i in range(warmup, len(self.steps) - 1)
            if i not in self.train_after_step
        ]


CLOCK = Clock()


def _patch_env() -> None:
    step_wait, reset = DummyVecEnv.step_wait, DummyVecEnv.reset

    def timed_step_wait(self: DummyVecEnv) -> Any:
        t = time.perf_counter()
        try:
            return step_wait(self)
        finally:
            end = time.perf_counter()
            CLOCK.env_s += end - t
            CLOCK.steps.append((t, end))

    def timed_reset(self: DummyVecEnv) -> Any:
        t = time.perf_counter()
        try:
            return reset(self)
        finally:
            CLOCK.env_s += time.perf_counter() - t

    DummyVecEnv.step_wait = timed_step_wait  # type: ignore[method-assign]
    DummyVecEnv.reset = timed_reset  # type: ignore[method-assign]


def _patch_train(cls: Any) -> None:
    if getattr(cls, "_bench_timed", False):
        return
    original = cls.train

    def timed_train(self: Any, gradient_steps: int, batch_size: int = 100) -> None:
        t = time.perf_counter()
        original(self, gradient_steps=gradient_steps, batch_size=batch_size)
        CLOCK.train_calls.append((gradient_steps, time.perf_counter() - t))
        CLOCK.train_after_step.add(len(CLOCK.steps) - 1)

    cls.train = timed_train
    cls._bench_timed = True


def measure(backend: str, algo: str, plays: int, seed: int, torch_threads: int, root: Path) -> dict[str, Any]:
    _patch_train(learners.algo_class(backend, algo))
    cfg = TrainConfig(
        algo=algo,  # type: ignore[arg-type]
        backend=backend,  # type: ignore[arg-type]
        run_dir=str(root / f"{backend}_{algo}"),
        env_id=ENV,
        plays=plays,
        seed=seed,
        session=f"bench-{backend}-{algo}",
        checkpoint_every=0,
        save_buffer=False,
        torch_threads=torch_threads,
        progress_bar=False,
    )
    CLOCK.reset()
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    result = train(cfg)
    wall = time.perf_counter() - t0
    actions = int(result["timesteps"])
    calls = list(CLOCK.train_calls)
    learner_s = sum(s for _, s in calls)
    grad_steps = sum(g for g, _ in calls)
    steady = calls[1:] if len(calls) > 1 else calls
    steady_rate = sum(g for g, _ in steady) / sum(s for _, s in steady) if steady else float("nan")
    first_s = calls[0][1] if calls else 0.0
    compile_s = max(0.0, first_s - calls[0][0] / steady_rate) if len(calls) > 1 else 0.0
    other_s = wall - CLOCK.env_s - learner_s
    gaps = CLOCK.loop_gaps()
    loop_s = sum(gaps) / len(gaps) if gaps else float("nan")  # per action, steady state
    setup_s = CLOCK.steps[0][0] - t0 if CLOCK.steps else 0.0  # sessions, model, buffer, first reset
    one_time_s = other_s - loop_s * actions  # setup, first actions (jit of the policy), final checkpoint
    row: dict[str, Any] = {
        "backend": backend,
        "algo": algo,
        "plays": int(result["plays"]),
        "actions": actions,
        "wall_s": round(wall, 2),
        "actions_per_s": round(actions / wall, 2),
        "train_calls": len(calls),
        "gradient_steps": grad_steps,
        "grad_steps_per_s": round(steady_rate, 1),
        "first_train_call_s": round(first_s, 2),
        "compile_s": round(compile_s, 2),
        "env_s": round(CLOCK.env_s, 2),
        "learner_s": round(learner_s, 2),
        "other_s": round(other_s, 2),
        "share_env": round(CLOCK.env_s / wall, 3),
        "share_learner": round(learner_s / wall, 3),
        "share_other": round(other_s / wall, 3),
        "env_ms_per_action": round(1e3 * CLOCK.env_s / actions, 2),
        "loop_ms_per_action": round(1e3 * loop_s, 2),
        "setup_s": round(setup_s, 2),
        "one_time_s": round(one_time_s, 2),
        "load_avg_1min": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }
    if algo == "sac":
        n = PAPER_PLAYS * cfg.drops_per_play  # SAC: one gradient step per action
        per_action = CLOCK.env_s / actions + loop_s + 1 / steady_rate
        row["projected_3000_plays_min"] = round((n * per_action + compile_s + one_time_s) / 60, 1)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plays", type=int, default=50, help="plays of each SAC run (an update every 10 plays)")
    ap.add_argument("--td3-plays", type=int, default=80, help="plays of each TD3 run (an update every 40); 0: none")
    ap.add_argument("--backends", default="sb3,sbx")
    ap.add_argument("--repeat", type=int, default=1, help="SAC runs of each backend, interleaved (the load drifts)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--torch-threads", type=int, default=1, help="torch threads of the sb3 learner (the default 1)")
    ap.add_argument("--out", default=None, help="also write the rows as JSON")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    _patch_env()
    backends = args.backends.split(",")
    runs = [(b, "sac", args.plays) for _ in range(args.repeat) for b in backends]
    if args.td3_plays > 0:
        runs += [(b, "td3", args.td3_plays) for b in backends]
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="deepbuilder-learner-speed-") as tmp:
        for k, (backend, algo, plays) in enumerate(runs):
            row = measure(backend, algo, plays, args.seed, args.torch_threads, Path(tmp) / str(k))
            rows.append(row)
            print(json.dumps(row), flush=True)
    print()
    print(f"command: {command_line()}")
    print(f"machine: {machine()}; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} at the end")
    print(f"{'run':<9} {'actions':>7} {'wall s':>7} {'act/s':>6} {'grad/s':>7} {'compile s':>9} "
          f"{'env %':>6} {'learner %':>9} {'other %':>7} {'env ms/act':>10} {'loop ms/act':>11} {'3000 plays':>10}")
    for r in rows:
        proj = f"{r['projected_3000_plays_min']} min" if "projected_3000_plays_min" in r else "-"
        print(f"{r['backend'] + ' ' + r['algo']:<9} {r['actions']:>7} {r['wall_s']:>7} {r['actions_per_s']:>6} "
              f"{r['grad_steps_per_s']:>7} {r['compile_s']:>9} {100 * r['share_env']:>6.1f} "
              f"{100 * r['share_learner']:>9.1f} {100 * r['share_other']:>7.1f} {r['env_ms_per_action']:>10} "
              f"{r['loop_ms_per_action']:>11} {proj:>10}")
    if args.out:
        Path(args.out).write_text(json.dumps({"command": command_line(), "machine": machine(), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
