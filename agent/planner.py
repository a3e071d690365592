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

A shape brief (``beam`` > 0, the default 12) is planned first by a beam search over partial builds
(:mod:`agent.shape_planner`: candidates over the target's slots that keep the scene's printing rules, scored by the
exact check's IoU); when it fails the CEM plans too and the better plan is kept. The CEM alone scores 0/20 on every
shape brief: a segment printed full height first leaves no room to print its neighbours (the nozzle and the print
head must clear it), and the score, the IoU now, cannot see that one step ahead
(bench/results/issue35_shapes.md).

Simulated actions spent = every trial act plus every committed act of every attempt (and a replay's); the helpers'
copies of the committed acts are counted apart (``mirrored``).

Several instances (``helpers``): a round's trials spread over the env and its helpers -- other envs of the same
brief and scene config, each with its own scene (its own worker on the manager, or in this process). A snapshot
lives in one scene, so every instance is kept in the same state: each attempt resets them all with the same seed
(and brief), and each committed action is acted on every one (the scene is deterministic); after the reset and
after every commit their goals and what they built are compared, and :class:`InstancesDiverged` is raised when they
differ. Candidate ``i`` of a round is tried on instance ``i % N``, from that instance's snapshot; the candidates come
from the planner's one generator and the scores are gathered in candidate order, so the plan -- candidates, scores,
committed actions -- is the one a single instance makes. Over HTTP the instances work in threads, one per instance
(each call a request to its own worker process: the threads wait on the sockets, not on the GIL). In this process
they take turns (``parallel`` False, the default there): a scene's pybullet and mesh calls hold the GIL (8
trials took 64 ms on one scene and 64 ms on two scenes in two threads: bench/results/issue35_planner_instances.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Literal, TypeVar

import numpy as np

from agent import briefs as briefs_mod
from agent.briefs import checks
from agent.envs import printing_api
from agent.envs.backends import LocalBackend
from agent.plan_result import PlanResult

T = TypeVar("T")
#: how far (in units of the play volume's height) two instances' built height maps may differ after a commit: a union
#: reached along another CSG history rounds differently (1e-10 m^3 in a segment's volume), never by a millimetre
DIVERGENCE_ATOL = 1e-6


class InstancesDiverged(RuntimeError):
    """The planner's instances no longer hold the same scene (a snapshot of one would not stand for the others)."""


Score = Literal["check", "goal"]


class CemPlanner:
    """See the module doc; ``env`` a :class:`agent.envs.goal_printing.PrintingGoalEnv` (HTTP or in-process)."""

    def __init__(self, env: Any, population: int = 8, iterations: int = 2, elite: int = 2, std: float = 0.15,
                 patience: int = 2, score: Score = "check", restarts: int = 2, seed: int = 0,
                 helpers: Sequence[Any] = (), parallel: bool | None = None, beam: int = 12) -> None:
        """``helpers``: further envs of the same briefs and scene config whose scenes try a share of each round's
        candidates (the module doc); ``parallel``: whether the instances work in threads (default: when none of
        them runs its scene in this process); ``beam``: the width of the search over partial builds that plans a
        shape brief (:class:`agent.shape_planner.ShapeBeam`; 0: the CEM, as for the other families)."""
        if score not in ("check", "goal"):
            raise ValueError(f"expected score check or goal, got {score!r}")
        if beam < 0:
            raise ValueError(f"expected beam 0 (off) or a width >= 1, got {beam}")
        self.beam = beam
        self.env, self.population, self.iterations, self.elite = env.unwrapped, population, iterations, elite
        self.std, self.patience, self.score, self.restarts = std, patience, score, restarts
        self.rng = np.random.default_rng(seed)
        self.envs: list[Any] = [self.env, *(h.unwrapped for h in helpers)]
        if len({id(e) for e in self.envs}) < len(self.envs) or len({id(e.backend) for e in self.envs}) < len(self.envs):
            raise ValueError("expected helpers with scenes of their own, got the same env or backend twice")
        for h in self.envs[1:]:
            if h.scene_cfg != self.env.scene_cfg:
                raise ValueError(f"expected helpers with the env's scene config, got {h.scene_cfg.model_dump()} "
                                 f"beside {self.env.scene_cfg.model_dump()}")
        if parallel is None:
            parallel = not any(isinstance(e.backend, LocalBackend) for e in self.envs)
        self.parallel = parallel and len(self.envs) > 1
        self._pool: ThreadPoolExecutor | None = None

    def _each(self, fn: Callable[[int, Any], T]) -> list[T]:
        """``fn(k, env)`` for every instance ``k``, in threads when ``parallel``; the results in instance order."""
        if not self.parallel:
            return [fn(k, e) for k, e in enumerate(self.envs)]
        if self._pool is None:
            self._pool = ThreadPoolExecutor(len(self.envs), thread_name_prefix="planner")
        futures = [self._pool.submit(fn, k, e) for k, e in enumerate(self.envs)]
        return [f.result() for f in futures]

    def close(self) -> None:
        """End the threads (the envs are the caller's)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> CemPlanner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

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

    def _measure(self, info: dict[str, Any], achieved: np.ndarray, desired: np.ndarray,
                 env: Any = None) -> tuple[float, bool]:
        """The score of ``env``'s scene (the planner's env by default) as it stands (the module doc) and whether
        the exact check succeeds there."""
        env = self.env if env is None else env
        vh = float(env.scene_cfg.volume_height)
        goal = float(checks.goal_distance(achieved, desired, vh))
        if self.score == "goal":
            return goal, False
        result = env.check_now(info)
        return result.distance + goal, result.success

    def _try(self, env: Any, action: np.ndarray, desired: np.ndarray) -> float:
        reply = env.backend.call(printing_api.STEP_COMMAND, {printing_api.ACTION_ARG: action.tolist()})
        step = printing_api.parse_step(reply)
        achieved = step.observation[: desired.size] / float(env.scene_cfg.volume_height)
        return self._measure(step.as_info(), achieved, desired, env)[0]

    def _trials(self, snaps: list[int], cands: np.ndarray, desired: np.ndarray) -> list[float]:
        """The scores of ``cands``, candidate ``i`` tried on instance ``i % N`` from its snapshot ``snaps[i % N]``
        (each tried, scored and undone); in candidate order."""
        n = len(self.envs)

        def share(k: int, env: Any) -> list[float]:
            scores = []
            for a in cands[k::n]:
                scores.append(self._try(env, a, desired))
                env.backend.call("restore", {"snapshot": snaps[k]})
            return scores

        shares = self._each(share)
        return [shares[i % n][i // n] for i in range(len(cands))]

    def _search(self, snaps: list[int], means: np.ndarray, desired: np.ndarray,
                out: PlanResult) -> tuple[np.ndarray, float]:
        """One receding-horizon CEM search from the instances' snapshots ``snaps`` (one each, of the same state):
        the best candidate and its score."""
        std = np.full(7, self.std)
        std[3:5] = 0.05  # the nozzle's lean: mostly upright
        best_a, best_d = means[0].copy(), math.inf
        for it in range(self.iterations):
            # the first round around each of the most lacking cells (the first exactly there), then the elite's
            cands = np.clip(self.rng.normal(means, std, (self.population, 7)), -1.0, 1.0)
            if it == 0:
                cands[0] = means[0]
            scores = self._trials(snaps, cands, desired)
            out.simulated += len(cands)
            out.rounds.append((cands.copy(), scores))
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
        the plan fails. The env is left as the best plan's actions build it (a failed best is replayed); the helpers
        as the last attempt's. A shape brief with ``beam`` is planned first by
        :class:`agent.shape_planner.ShapeBeam` on the env alone; when that fails, by the CEM too, and the better of the
        two is the plan (its simulated actions those of both)."""
        if not (self.beam and self._kind(seed, brief) == "shape"):
            return self._plan_cem(seed, brief)
        from agent.shape_planner import ShapeBeam

        shaped = ShapeBeam(self, self.beam).plan(seed, brief)
        if shaped.success:
            return shaped
        cem = self._plan_cem(seed, brief)
        if cem.success or cem.distance < shaped.distance:
            cem.simulated += shaped.simulated
            return cem
        shaped.simulated += cem.simulated + self._replay(seed, brief, shaped)
        shaped.attempts += cem.attempts
        return shaped

    def _plan_cem(self, seed: int, brief: Any) -> PlanResult:
        """:meth:`plan` by the CEM: attempts from the reset while they fail, the best one left in the env."""
        best = last = self._attempt(seed, brief)
        simulated, attempts, mirrored, rounds = best.simulated, 1, best.mirrored, list(best.rounds)
        while not best.success and attempts <= self.restarts:
            last = self._attempt(seed, brief)
            simulated, attempts, mirrored = simulated + last.simulated, attempts + 1, mirrored + last.mirrored
            rounds += last.rounds
            if last.success or last.distance < best.distance:
                best = last
        if best is not last:
            simulated += self._replay(seed, brief, best)
        best.simulated, best.attempts, best.mirrored, best.rounds = simulated, attempts, mirrored, rounds
        return best

    def _kind(self, seed: int, brief: Any) -> str:
        """The family of the goal the env draws at the reset of ``seed`` (``brief``: the one asked, else drawn)."""
        if brief is not None:
            return str((briefs_mod.load(brief) if isinstance(brief, str) else brief).kind)
        if len(self.env.briefs) == 1:
            return str(self.env.briefs[0].kind)
        self.env.reset(seed=seed)
        return str(self.env.goal.kind)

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

    def _agree(self, steps: list[tuple[Any, ...]], when: str) -> None:
        """Raise :class:`InstancesDiverged` unless every instance's reset or step reply ``steps[k]`` (obs first, its
        info last) matches the planner's env's: the goal, the built height map, the segments and the height."""
        obs0, info0 = steps[0][0], steps[0][-1]
        for k, step in enumerate(steps[1:], start=1):
            obs, info = step[0], step[-1]
            what: list[str] = []
            if not np.array_equal(obs["desired_goal"], obs0["desired_goal"]):
                what.append("the goal drawn (desired_goal)")
            gap = float(np.max(np.abs(obs["achieved_goal"] - obs0["achieved_goal"]), initial=0.0))
            if gap > DIVERGENCE_ATOL:
                what.append(f"the built height map (achieved_goal, by up to {gap:.3g})")
            for key in ("segment_count", "height_after"):
                a, b = info0.get(key), info.get(key)
                if (a is None) != (b is None) or (a is not None and abs(float(a) - float(b)) > DIVERGENCE_ATOL):
                    what.append(f"{key} ({b} beside {a})")
            if what:
                raise InstancesDiverged(f"expected the planner's instances in one state {when}, got instance {k} "
                                        f"({self.envs[k].session}) different in {', '.join(what)}: its scene is not "
                                        f"the env's (another config, brief or scene code?)")

    def _commit(self, snaps: list[int], action: np.ndarray) -> list[tuple[Any, ...]]:
        """Back to each instance's snapshot (dropped) and ``action`` acted through its env: the step replies."""
        def commit(k: int, env: Any) -> tuple[Any, ...]:
            env.backend.call("restore", {"snapshot": snaps[k], "drop": True})
            return tuple(env.step(action))

        return self._each(commit)

    def _attempt(self, seed: int, brief: Any) -> PlanResult:
        options = {"brief": brief} if brief is not None else None
        starts = self._each(lambda k, e: e.reset(seed=seed, options=options))
        self._agree(starts, f"after the reset of seed {seed}")
        obs = starts[0][0]
        out = PlanResult()
        desired = obs["desired_goal"]
        current, _ = self._measure({}, obs["achieved_goal"], desired)
        stale, done, info = 0, False, {}
        while not done:
            snaps = self._each(lambda k, e: int(e.backend.call("snapshot", {})["snapshot"]))
            means = self._proposals(obs["achieved_goal"], desired, self.population)
            best_a, best_d = self._search(snaps, means, desired, out)
            stale = stale + 1 if best_d >= current - 1e-9 else 0
            steps = self._commit(snaps, best_a.astype(np.float32))
            self._agree(steps, f"after committed action {len(out.actions) + 1}")
            obs, _, terminated, truncated, info = steps[0]
            out.simulated += 1
            out.mirrored += len(self.envs) - 1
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
