"""A planner that builds a brief with the simulation as its model (issue 35).

Receding-horizon cross-entropy method over one action at a time: before each committed action the scene is kept
(``snapshot``), ``population`` candidate actions a round are tried on the true model -- each one act, scored, and
undone (``restore``) -- and the ``elite`` best refit the Gaussian for the next of ``iterations`` rounds. The best
candidate is then acted for real through the env (the scene is deterministic: the same reply). The first round's
candidates spread over the goal's most lacking required cells, one around each (their x, y as the
structure-relative action spans the field; 1 cm into what lies under it): the planner knows its goal, not how to
build it.

A candidate's score (``score="check"``, the default) is the brief's own distance -- the exact check on the state
mesh (:func:`agent.briefs.checks.check`: one ``state_mesh`` call, about 1 ms beside a trial's 17 ms) -- plus the goal
vectors' distance (:func:`agent.briefs.checks.goal_distance`). The goal vectors alone (``score="goal"``, the planner
before) read a height map of 3 cm cells at their centres: a canopy's map is met while the strips between the outer
centres and the rectangle's edges lie bare and the exact coverage stays under the brief's 80 % (62-79 % in all 7
held-out canopies that plan failed); every candidate then scores 0, and the plan gave up.

An attempt ends when the env's episode does (the goal vectors met and the exact check agreeing, or the brief's
``max_actions``), when the exact check succeeds, or when no candidate lessens the score (``patience`` times in a
row). A failed attempt is planned again from the same reset, up to ``restarts`` times (the sampling goes on: other
candidates); the best attempt is the plan, and the env is left as its actions build it (acted again when an
earlier attempt was the best).

Simulated actions spent = every trial act plus every committed act of every attempt (and a replay's). One instance
plans one episode; several planners on several instances of the manager run side by side (``deepbuilder design``
runs one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from agent.briefs import checks
from agent.envs import printing_api


@dataclass
class PlanResult:
    actions: list[list[float]] = field(default_factory=list)
    success: bool = False
    distance: float = 1.0
    simulated: int = 0
    segments: int = 0
    attempts: int = 1
    info: dict[str, Any] = field(default_factory=dict)

    def row(self, seed: int) -> dict[str, Any]:
        play = self.info.get("play", {})
        return {"policy": "planner", "seed": seed, "brief": play.get("brief", ""), "kind": play.get("brief_kind", ""),
                "success": self.success, "distance": self.distance, "actions": len(self.actions),
                "segments": self.segments, "simulated": self.simulated, "attempts": self.attempts}


Score = Literal["check", "goal"]


class CemPlanner:
    """See the module doc; ``env`` a :class:`agent.envs.goal_printing.PrintingGoalEnv` (HTTP or in-process)."""

    def __init__(self, env: Any, population: int = 8, iterations: int = 2, elite: int = 2, std: float = 0.15,
                 patience: int = 2, score: Score = "check", restarts: int = 2, seed: int = 0) -> None:
        if score not in ("check", "goal"):
            raise ValueError(f"expected score check or goal, got {score!r}")
        self.env, self.population, self.iterations, self.elite = env.unwrapped, population, iterations, elite
        self.std, self.patience, self.score, self.restarts = std, patience, score, restarts
        self.rng = np.random.default_rng(seed)

    def _proposals(self, achieved: np.ndarray, desired: np.ndarray, k: int) -> np.ndarray:
        """``(k, 7)``: the structure-relative actions 1 cm into what lies over the ``k`` most lacking required cells
        (repeated when fewer lack; the field's centre when none is required)."""
        from simulation.sim.printing_cell import action_into

        env = self.env
        cfg = env.scene_cfg
        xs, ys = checks.cell_centres(cfg, env.cells)
        lack = np.where(desired > 0, desired - achieved, -np.inf)
        order = [int(c) for c in np.argsort(-lack) if np.isfinite(lack[c])][:k]
        if not order:
            return np.zeros((k, 7))
        out = []
        for n in range(k):
            i, j = divmod(order[n % len(order)], env.cells)
            out.append(action_into(cfg, float(xs[i]), float(ys[j]), 0.01))
        return np.asarray(out)

    def _measure(self, info: dict[str, Any], achieved: np.ndarray, desired: np.ndarray) -> tuple[float, bool]:
        """The score of the scene as it stands (the module doc) and whether the exact check succeeds there."""
        vh = float(self.env.scene_cfg.volume_height)
        goal = float(checks.goal_distance(achieved, desired, vh))
        if self.score == "goal":
            return goal, False
        result = self.env.check_now(info)
        return result.distance + goal, result.success

    def _try(self, action: np.ndarray, desired: np.ndarray) -> float:
        reply = self.env.backend.call(printing_api.STEP_COMMAND, {printing_api.ACTION_ARG: action.tolist()})
        step = printing_api.parse_step(reply)
        achieved = step.observation[: desired.size] / float(self.env.scene_cfg.volume_height)
        return self._measure(step.as_info(), achieved, desired)[0]

    def _search(self, snap: Any, means: np.ndarray, desired: np.ndarray, out: PlanResult) -> tuple[np.ndarray, float]:
        """One receding-horizon CEM search from the snapshot ``snap``: the best candidate and its score."""
        backend = self.env.backend
        std = np.full(7, self.std)
        std[3:5] = 0.05  # the nozzle's lean: mostly upright
        best_a, best_d = means[0].copy(), math.inf
        for it in range(self.iterations):
            # the first round around each of the most lacking cells (the first exactly there), then the elite's
            cands = np.clip(self.rng.normal(means, std, (self.population, 7)), -1.0, 1.0)
            if it == 0:
                cands[0] = means[0]
            scores = []
            for a in cands:
                scores.append(self._try(a, desired))
                backend.call("restore", {"snapshot": snap})
                out.simulated += 1
            order = np.argsort(scores)
            if scores[order[0]] < best_d:
                best_a, best_d = cands[order[0]].copy(), float(scores[order[0]])
            top = cands[order[: self.elite]]
            means, std = top.mean(axis=0), np.maximum(top.std(axis=0), 0.02)
        return best_a, best_d

    def _end_here(self, info: dict[str, Any]) -> None:
        """End the plan before the env does: the exact check of the structure as it stands into ``info``."""
        env = self.env
        result = env.check_now(info)
        info["play"] = {**info.get("play", {}), "brief": env.goal.brief.name, "brief_kind": env.goal.kind,
                        "brief_success": result.success, "brief_distance": result.distance,
                        "final_segments": info.get("segment_count", 0)}

    def plan(self, seed: int, brief: Any = None) -> PlanResult:
        """Plan one episode from the env's reset of ``seed``; up to ``restarts`` times again from that reset while
        the plan fails. The env is left as the best plan's actions build it (a failed best is replayed)."""
        best = last = self._attempt(seed, brief)
        simulated, attempts = best.simulated, 1
        while not best.success and attempts <= self.restarts:
            last = self._attempt(seed, brief)
            simulated, attempts = simulated + last.simulated, attempts + 1
            if last.success or last.distance < best.distance:
                best = last
        if best is not last:
            simulated += self._replay(seed, brief, best)
        best.simulated, best.attempts = simulated, attempts
        return best

    def _replay(self, seed: int, brief: Any, result: PlanResult) -> int:
        """Act ``result``'s actions again from the reset of ``seed`` (its info refreshed); the acts spent."""
        env = self.env
        env.reset(seed=seed, options={"brief": brief} if brief is not None else None)
        info: dict[str, Any] = {}
        done = False
        for a in result.actions:
            _, _, terminated, truncated, info = env.step(np.asarray(a, dtype=np.float32))
            done = terminated or truncated
        if not done:
            self._end_here(info)
        result.info = info
        return len(result.actions)

    def _attempt(self, seed: int, brief: Any) -> PlanResult:
        env = self.env
        obs, _ = env.reset(seed=seed, options={"brief": brief} if brief is not None else None)
        out = PlanResult()
        backend, desired = env.backend, obs["desired_goal"]
        current, _ = self._measure({}, obs["achieved_goal"], desired)
        stale, done, info = 0, False, {}
        while not done:
            snap = backend.call("snapshot", {})["snapshot"]
            means = self._proposals(obs["achieved_goal"], desired, self.population)
            best_a, best_d = self._search(snap, means, desired, out)
            backend.call("restore", {"snapshot": snap, "drop": True})
            stale = stale + 1 if best_d >= current - 1e-9 else 0
            obs, _, terminated, truncated, info = env.step(best_a.astype(np.float32))
            out.simulated += 1
            out.actions.append([round(float(v), 6) for v in best_a])
            current, met = self._measure(info, obs["achieved_goal"], desired)
            done = terminated or truncated
            if not done and (met or stale >= self.patience):  # met, or nothing helps: end, checked as it stands
                self._end_here(info)
                done = True
        play = info.get("play", {})
        out.success, out.distance = bool(play.get("brief_success")), float(play.get("brief_distance", 1.0))
        out.segments, out.info = int(play.get("final_segments", info.get("segment_count", 0))), info
        return out
