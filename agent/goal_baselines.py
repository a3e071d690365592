"""The references of building to a brief (issue 35), played as a learner is evaluated: per brief family a scripted
policy that reads the goal (:class:`BriefOracle`), beside :class:`agent.baselines.RandomPolicy`, the best constant
action (:func:`best_constant_goal`; absolute, or in the goal's frame of :mod:`agent.goal_anchor`) and the planner
(:mod:`agent.planner`).

:func:`brief_rows` plays one episode per seed on a goal env (:class:`agent.envs.goal_printing.PrintingGoalEnv`)
and returns a row per episode: the brief, its family, the exact check's success and distance, the actions spent
and the segments printed; :func:`summary` gives per family the success rate with a Wilson 95 % interval and the
median actions. Seeds: training 0.., held-out evaluation 100000.. (as ``deepbuilder reproduce``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from agent.baselines import ORACLE_DEPTH, ORACLE_YAWS, ConstantPolicy, Policy, printed

#: the first held-out evaluation seed (agent.reproduce's)
HELD_OUT_SEED = 100_000
#: a segment's width (m): the oracle's spacing over a canopy's rectangle and along a bridge
STEP_M = 0.07


class BriefOracle:
    """Scripted per family, reading the goal of the reset (``info["goal"]``) and the blocks, with the structure-relative
    pose action (each print lowered onto what lies under it, :data:`ORACLE_DEPTH` into it): column -- at the goal's
    point until the episode ends; canopy -- at points :data:`STEP_M` apart over the rectangle, each once; bridge --
    along the line between the blocks, turned along it, from both ends inward; shape -- per target box, its centre
    once per segment height of the box, turned as the box, lowest boxes first. A print that fails is tried at the
    next yaw of :data:`ORACLE_YAWS` (a point failing at every yaw is skipped); with nothing left it repeats its last
    action."""

    name = "scripted"

    def __init__(self, cfg: Any) -> None:
        from simulation.sim.printing_cell import action_into

        if cfg.pose_height != "structure":
            raise ValueError(f"expected the structure-relative pose action for the scripted policy, got "
                             f"{cfg.action_mode} with {cfg.pose_height}")
        self.cfg, self._into = cfg, action_into
        self.todo: list[list[float]] = []  # x, y, prints left (inf: until the end), yaw index, rotation (rad)
        self.last = np.zeros(7, dtype=np.float32)
        self.current: list[float] | None = None

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        goal, blocks = info["goal"], info.get("blocks", [])
        kind, p = goal["kind"], goal["params"]
        seg = float(self.cfg.segment_size[2])
        if kind == "column":
            self.todo = [[p[0], p[1], math.inf, 0, 0.0]]
        elif kind == "canopy":
            xs = np.arange(p[0] + STEP_M / 2, p[2], STEP_M) if p[2] - p[0] > STEP_M else [(p[0] + p[2]) / 2]
            ys = np.arange(p[1] + STEP_M / 2, p[3], STEP_M) if p[3] - p[1] > STEP_M else [(p[1] + p[3]) / 2]
            self.todo = [[float(x), float(y), 1, 0, 0.0] for x in xs for y in ys]
        elif kind == "bridge":
            (ax, ay, _), (bx, by, _) = (b["position"] for b in blocks[:2])
            n = max(2, math.ceil(math.hypot(bx - ax, by - ay) / STEP_M))
            along = math.atan2(by - ay, bx - ax)
            line = [[ax + (bx - ax) * t, ay + (by - ay) * t, 1, 0, along] for t in np.linspace(0.0, 1.0, n + 1)]
            # from both ends inward, so that the two halves grow at one height and meet over the gap
            self.todo = [line[k // 2] if k % 2 == 0 else line[-1 - k // 2] for k in range(len(line))]
        else:
            boxes = sorted(goal["boxes"], key=lambda b: b[2] - b[5] / 2)
            self.todo = [[b[0], b[1], max(1, round(b[5] / seg)), 0, b[6]] for b in boxes]
        self.current = None

    def act(self, obs: Any) -> np.ndarray:
        while self.todo:
            point = self.todo[0]
            try:
                turn = (point[4] + math.pi / 2) % math.pi - math.pi / 2  # a cuboid repeats every 180 deg
                a = self._into(self.cfg, point[0], point[1], ORACLE_DEPTH, turn)
            except ValueError:  # outside the action's range
                self.todo.pop(0)
                continue
            a[5] = ORACLE_YAWS[int(point[3])]
            self.current, self.last = point, np.asarray(a, dtype=np.float32)
            return self.last.copy()
        self.current = None
        return self.last.copy()

    def after(self, info: dict[str, Any]) -> None:
        point = self.current
        if point is None or point not in self.todo:
            return
        if printed(info):
            point[2] -= 1
            point[3] = 0
            if point[2] <= 0:
                self.todo.remove(point)
            return
        point[3] += 1
        if point[3] >= len(ORACLE_YAWS):
            self.todo.remove(point)


def play_brief(env: Any, policy: Policy, seed: int, brief: Any = None) -> dict[str, Any]:
    """One episode of ``policy`` (a brief given, or the env's draw); its row (see the module doc)."""
    obs, info = env.reset(seed=seed, options={"brief": brief} if brief is not None else None)
    policy.reset(obs, info)
    done, steps = False, 0
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        policy.after(info)
        steps += 1
        done = terminated or truncated
    play = info.get("play", {})
    return {"seed": seed, "brief": play.get("brief", ""), "kind": play.get("brief_kind", ""),
            "success": bool(play.get("brief_success", False)), "distance": float(play.get("brief_distance", 1.0)),
            "actions": steps, "segments": int(play.get("final_segments", 0)), "simulated": steps}


def brief_rows(env: Any, policy: Policy, seeds: Sequence[int], briefs: Sequence[Any] | None = None
               ) -> list[dict[str, Any]]:
    """A row per seed (per brief given, each on every seed)."""
    return [{"policy": policy.name, **play_brief(env, policy, s, b)} for b in (briefs or [None]) for s in seeds]


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, (centre - half) / (1 + z * z / n)), min(1.0, (centre + half) / (1 + z * z / n))


def summary(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (policy, brief): episodes, success rate and its Wilson interval, median distance, actions, segments and
    simulated actions (the planner's trials and its committed actions)."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["policy"], r["brief"]), []).append(r)
    out = []
    for (policy, brief), rs in groups.items():
        k = sum(r["success"] for r in rs)
        lo, hi = wilson(k, len(rs))
        out.append({"policy": policy, "brief": brief, "kind": rs[0]["kind"], "episodes": len(rs),
                    "success": k / len(rs), "success_lo": lo, "success_hi": hi,
                    "distance": float(np.median([r["distance"] for r in rs])),
                    "actions": float(np.median([r["actions"] for r in rs])),
                    "segments": float(np.median([r["segments"] for r in rs])),
                    "simulated": float(np.median([r["simulated"] for r in rs]))})
    return out


def best_constant_goal(env: Any, seeds: Sequence[int], *, iterations: int = 3, population: int = 8, elite: int = 2,
                       seed: int = 0, progress: Callable[[int, float], None] | None = None,
                       policy_of: Callable[[np.ndarray], Policy] = ConstantPolicy) -> np.ndarray:
    """The best constant action for the env's briefs by the cross-entropy method on training ``seeds``: scored by
    the success rate plus (1 - the mean distance) / 10 (a tie-break toward nearer misses). ``policy_of`` plays a
    candidate (e.g. :class:`agent.goal_anchor.AnchoredConstantPolicy`: a constant in the goal's frame)."""
    rng = np.random.default_rng(seed)
    size = int(np.prod(env.action_space.shape))
    mean, std = np.zeros(size), np.full(size, 0.6)
    best_a, best_s = np.zeros(size), -np.inf
    for it in range(iterations):
        cands = np.clip(rng.normal(mean, std, (population, size)), -1.0, 1.0)
        scores = []
        for a in cands:
            rows = brief_rows(env, policy_of(a), seeds)
            scores.append(np.mean([r["success"] for r in rows]) + (1 - np.mean([r["distance"] for r in rows])) / 10)
        order = np.argsort(scores)[::-1]
        if scores[order[0]] > best_s:
            best_a, best_s = cands[order[0]].copy(), float(scores[order[0]])
        top = cands[order[:elite]]
        mean, std = top.mean(axis=0), np.maximum(top.std(axis=0), 0.05)
        if progress is not None:
            progress(it, best_s)
    return best_a.astype(np.float32)
