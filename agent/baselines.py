"""The references a learner is measured against, played exactly as a learner is evaluated (issue 30).

A figure that a constant action or a fixed pattern reaches is no learning evidence. Every learning claim stands
beside, on the same held-out seeds:

* :class:`RandomPolicy` -- uniform random actions;
* :class:`ConstantPolicy` -- one action every step; :func:`best_constant` searches it (the cross-entropy method
  over constant actions, on training seeds, so that the figure is not chosen on the seeds it is reported on);
* a scripted oracle that reads the true state: :class:`PrintOracle` (case B: a column on each initial block in
  turn, lowest column first, each segment sunk 1 cm into the top of the last, leaning and stepping toward the
  robot where a straight print fails) and :class:`StackOracle` (case A: every drop at the tallest stack's top, the
  least clearance).

A policy here is anything with ``reset(obs, info)``, ``act(obs)`` and ``after(info)``; :class:`ModelPolicy` wraps
a trained model (``predict``). :func:`play` runs one episode and returns the env's ``info["play"]``;
:func:`rows_of` turns plays into the case's evaluation rows (:mod:`agent.cases`). :func:`block_sweep` is the test
only a state-reading policy passes: one initial block placed in turn at each point of a grid over the field, the
rest of the start fixed, and how much each policy builds on it there.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from agent.cases import Case

logger = logging.getLogger(__name__)

#: the depth (m) the oracle sinks a segment into the top it prints on (the scripted columns' of bench/)
ORACLE_DEPTH = 0.01
#: the yaws (action units: the print head turned about the nozzle) the oracle tries in turn at a failing column
ORACLE_YAWS = (0.0, 1.0, -1.0, 0.5, -0.5)
#: how :class:`PrintOracle` prints a column's next segment, tried in turn where it fails (a column keeps the one
#: that printed last): the print's step from the top of the structure toward the robot's base (m), the nozzle's lean
#: toward the base (action units of the lean, 1 = ``max_tilt_deg``) and the yaw (action units). Straight down over
#: the top alone reached 7 segments at the sweep's far row (the IK has no solution over x -0.94 m above 0.65 m) and
#: 7-8 near the robot (the forearm hits the print head); a lean of 0.3 or a 2 cm step prints on, to 10-12
#: segments at every sweep position (bench/results/case_b_sense/sweep_feasibility.md)
ORACLE_VARIANTS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.0), (0.0, 0.3, 0.0), (0.02, 0.0, 0.0), (0.02, 0.3, 0.0), (0.0, 0.6, 0.0), (0.04, 0.3, 0.0),
    (0.0, 0.0, 1.0), (0.0, 0.0, -1.0), (0.0, 0.0, 0.5), (0.0, 0.0, -0.5))
#: the oracle before its lean and step (issue 30's first sweep): the yaws alone, straight down over the block
ORACLE_YAWS_ONLY: tuple[tuple[float, float, float], ...] = tuple((0.0, 0.0, y) for y in ORACLE_YAWS)


def printed(info: dict[str, Any]) -> bool:
    """Whether a printing step's ``info`` says it printed: printable and with a tool path (a reply without the
    ``printable`` flag, e.g. case A's, counts as printed: nothing there was refused)."""
    return bool(info.get("printable", True)) and not info.get("toolpath_failed")


class Policy(Protocol):
    name: str

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...

    def after(self, info: dict[str, Any]) -> None: ...


class _Stateless:
    name = "stateless"

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        return None

    def after(self, info: dict[str, Any]) -> None:
        return None


class RandomPolicy(_Stateless):
    """Uniform random actions in ``[-1, 1]^n`` from a seeded generator."""

    name = "random"

    def __init__(self, size: int, seed: int = 0) -> None:
        self.size, self.rng = size, np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.size).astype(np.float32)


class ConstantPolicy(_Stateless):
    """The same ``action`` every step."""

    name = "constant"

    def __init__(self, action: Sequence[float] | np.ndarray) -> None:
        self.action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.action.copy()


#: an anchored frame's largest |anchor| in action units before tanh's inverse (atanh(0.95) = 1.83): the goal's frame
#: (agent.goal_anchor) and the relative actor's (agent.critic_features)
ANCHOR_CLIP = 0.95


def shifted(values: np.ndarray, anchors: np.ndarray) -> np.ndarray:
    """``values`` (action units, ``(n,)``) read in a frame anchored at ``anchors`` ``(n,)``: ``tanh(atanh(clip(anchors,
    +-ANCHOR_CLIP)) + atanh(values))``, as an anchored actor's squashed mean (0 gives the anchor)."""
    c = np.clip(np.asarray(anchors, dtype=np.float64), -ANCHOR_CLIP, ANCHOR_CLIP)
    return np.tanh(np.arctanh(c) + np.arctanh(np.clip(np.asarray(values, dtype=np.float64), -0.999, 0.999)))


class RelativeConstantPolicy(ConstantPolicy):
    """A constant action in the frame of an actor anchored on the observation (``--actor-relative``,
    :class:`agent.critic_features.AnchoredSquashedGaussianActor`): action value ``a_k`` is
    ``tanh(atanh(clip(obs[o_k], +-ANCHOR_CLIP)) + atanh(action[a_k]))`` for each pair ``(o_k, a_k)``, the rest
    fixed; a zero value drops on what the observation locates (the tip)."""

    name = "constant in the actor's frame"

    def __init__(self, action: Sequence[float] | np.ndarray, pairs: Sequence[Sequence[int]]) -> None:
        super().__init__(action)
        self.pairs = [(int(o), int(a)) for o, a in pairs]

    def act(self, obs: np.ndarray) -> np.ndarray:
        out = self.action.astype(np.float64)
        flat = np.asarray(obs, dtype=np.float64).reshape(-1)
        o, a = [p[0] for p in self.pairs], [p[1] for p in self.pairs]
        out[a] = shifted(out[a], flat[o])
        return out.astype(np.float32)


class ModelPolicy(_Stateless):
    """A trained model's ``predict`` (deterministic: the mean action). ``resample_on_fail``: after a step that
    printed nothing (not printable, or its tool path failed) the next action is sampled from the policy instead of
    its mean -- a mean action in a state that a failed print left as it was is the same action, failing again to
    the end of the play; the scripted oracle likewise tries a variant where a print fails. Sampling uses torch's
    global generator (seed it for a replay)."""

    def __init__(self, model: Any, name: str = "learned", deterministic: bool = True,
                 resample_on_fail: bool = False) -> None:
        self.model, self.name, self.deterministic = model, name, deterministic
        self.resample_on_fail, self.failed = resample_on_fail, False

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.failed = False

    def act(self, obs: np.ndarray) -> np.ndarray:
        deterministic = self.deterministic and not (self.resample_on_fail and self.failed)
        action, _ = self.model.predict(obs, deterministic=deterministic)
        return np.asarray(action, dtype=np.float32)

    def after(self, info: dict[str, Any]) -> None:
        self.failed = not printed(info)


#: the x, y steps (the pose action's field units: 1 is half the field) of :class:`StepOnFail`'s n-th retry: a cell
#: of the 16 x 16 height field (0.125) in the four axis directions, then the four diagonals, then two cells
RETRY_STEPS: tuple[tuple[float, float], ...] = (
    (0.125, 0.0), (0.0, 0.125), (-0.125, 0.0), (0.0, -0.125),
    (0.125, 0.125), (-0.125, 0.125), (-0.125, -0.125), (0.125, -0.125),
    (0.25, 0.0), (0.0, 0.25), (-0.25, 0.0), (0.0, -0.25))


class StepOnFail:
    """``policy`` with its print moved after a print that printed nothing: after ``n`` failed prints in a row the
    action's x, y (values 0 and 1) are moved by the n-th of ``steps`` (:data:`RETRY_STEPS`, cycled), clipped to the
    action box. A refused tool path (an initial block in the way, the robot's reach) is a matter of where the print
    stands, which a resampled or a turned print at the same place does not change; the oracle likewise steps. A
    wrapper, so that a learner and a constant get the same retry (their difference stays the learning)."""

    def __init__(self, policy: Policy, steps: Sequence[tuple[float, float]] = RETRY_STEPS) -> None:
        if not steps:
            raise ValueError("expected at least one x, y step to retry with, got none")
        self.policy, self.steps, self.fails = policy, np.asarray(steps, dtype=np.float64), 0
        self.name = f"{policy.name}, stepped on fail"

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.fails = 0
        self.policy.reset(obs, info)

    def act(self, obs: np.ndarray) -> np.ndarray:
        action = np.asarray(self.policy.act(obs), dtype=np.float32).copy()
        if self.fails:
            step = self.steps[(self.fails - 1) % len(self.steps)]
            action[:2] = np.clip(action[:2] + step, -1.0, 1.0)
        return action

    def after(self, info: dict[str, Any]) -> None:
        self.fails = 0 if printed(info) else self.fails + 1
        self.policy.after(info)


class PrintOracle:
    """Case B's scripted oracle with the structure-relative pose action (``pose_height: "structure"``): it reads
    the initial blocks' true positions at the reset and grows a column on every block, the lowest column first (so
    that no column towers over a neighbour the print head must pass), each segment sunk :data:`ORACLE_DEPTH` into
    what lies under the nozzle, over the block's centre (moved by the steps its column took). When a column's next
    print fails (a collision, an unreachable pose, nothing printable) it tries the next of ``variants``
    (:data:`ORACLE_VARIANTS`: a step toward the robot's base, a lean toward it, a yaw) and keeps the one that
    printed; a column that fails at every variant is done. The aim does not follow the top of the structure: a
    leaning print lands a few cm outward of it, and aiming at that top walked a column off the field, 5 cm a print.
    With no column left it repeats its last action (it prints nothing more and costs a collision at most).
    ``variants=ORACLE_YAWS_ONLY`` is the oracle before the lean and the step (the yaws alone; the same plays)."""

    name = "oracle"

    def __init__(self, cfg: Any, variants: Sequence[tuple[float, float, float]] = ORACLE_VARIANTS) -> None:
        from simulation.sim.printing_cell import action_into

        if cfg.pose_height != "structure":
            raise ValueError(f"expected the structure-relative pose action for the oracle (action_mode pose, "
                             f"pose_height structure), got {cfg.action_mode} with {cfg.pose_height}")
        if not variants:
            raise ValueError("expected at least one way to print a column (variants), got none")
        self.cfg, self._into, self.variants = cfg, action_into, tuple(variants)
        #: per live column: x, y (m, where it prints), its top's height (m), the index of the variant it prints
        #: with, the index of its block
        self.columns: list[list[float]] = []
        #: per block, the x, y (m) of the top of the structure on it, as the scene last measured it
        self.tops: list[tuple[float, float]] = []
        self.current: list[float] | None = None
        #: the step (m, x and y) of the current print from its column's point
        self.step = (0.0, 0.0)
        self.last = np.zeros(7, dtype=np.float32)
        self.blocks = 0  # the blocks of the start (a column each, its index the fifth value)

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.columns = [[float(b["position"][0]), float(b["position"][1]), float(b["position"][2] + b["size"][2] / 2),
                         0, k] for k, b in enumerate(info.get("blocks", []))]
        self.blocks = len(self.columns)
        self.tops = [(c[0], c[1]) for c in self.columns]
        self.current = None

    def act(self, obs: np.ndarray) -> np.ndarray:
        while self.columns:
            col = min(self.columns, key=lambda c: c[2])
            shift, lean, yaw = self.variants[int(col[3])]
            r = float(np.hypot(col[0], col[1]))
            ux, uy = (-col[0] / r, -col[1] / r) if r > 0 else (0.0, 0.0)  # toward the base (the world's origin)
            try:
                a = self._into(self.cfg, col[0] + shift * ux, col[1] + shift * uy, ORACLE_DEPTH)
            except ValueError:  # outside the action's range: the next variant
                self._next_variant(col)
                continue
            a[3], a[4], a[5] = lean * ux, lean * uy, yaw
            self.current, self.step, self.last = col, (shift * ux, shift * uy), np.asarray(a, dtype=np.float32)
            return self.last.copy()
        self.current = None
        return self.last.copy()

    def _next_variant(self, col: list[float]) -> None:
        col[3] += 1
        if col[3] >= len(self.variants):
            self.columns.remove(col)

    def after(self, info: dict[str, Any]) -> None:
        tops = info.get("block_tops") or ()
        if len(tops) == self.blocks:
            self.tops = [(float(t[0]), float(t[1])) for t in tops]
        col = self.current
        if col is None:
            return
        if printed(info):
            col[0], col[1] = col[0] + self.step[0], col[1] + self.step[1]
            col[2] = float(info.get("height_after", col[2]))
            near = [t for t in tops if np.hypot(t[0] - col[0], t[1] - col[1]) < 0.05]
            if near:  # the top of the structure on this block, as the scene measured it
                col[2] = float(near[0][2])
            return
        self._next_variant(col)


class BlockAimOracle(PrintOracle):
    """:class:`PrintOracle` in the block-aimed action (the env's ``aim="block"``): the same columns, lowest first,
    each print the choice of its column's block (the middle of its share of the first value) offset from the top of
    the structure on it (as the scene last measured it: where the env's offset starts) to where the field oracle
    prints, then the oracle's depth, lean, yaw and rotation."""

    def __init__(self, cfg: Any, variants: Sequence[tuple[float, float, float]] = ORACLE_VARIANTS) -> None:
        super().__init__(cfg, variants)
        self.last_aimed = np.zeros(8, dtype=np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        from agent.envs.printing import AIM_REACH

        a = super().act(obs)
        if self.current is not None and self.blocks:
            k = int(self.current[4])
            choice = (2.0 * k + 1.0) / self.blocks - 1.0
            aim = (self.current[0] + self.step[0], self.current[1] + self.step[1])
            dx, dy = (float(np.clip((v - t) / AIM_REACH, -1.0, 1.0)) for v, t in zip(aim, self.tops[k], strict=True))
            self.last_aimed = np.asarray([choice, dx, dy, *a[2:]], dtype=np.float32)
        return self.last_aimed.copy()


class StackOracle:
    """Case A's scripted oracle with the structure-relative pose action and the tip observation (``--observe
    heights+tip``): every drop at the tallest stack's top (its x, y from the observation's tip), the least
    clearance, the block turned as the stack's; the field's centre while there is no stack. ``values``: the env's
    action values (6; 3 with ``straight_down``, where the lean and the yaw it holds at 0 are not part of the action)."""

    name = "oracle"

    def __init__(self, values: int = 6) -> None:
        if values not in (3, 6):
            raise ValueError(f"expected 3 or 6 action values, got {values}")
        self.values = values
        self.xy = np.zeros(2, dtype=np.float32)

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.xy = np.asarray(obs[-4:-2], dtype=np.float32) if obs[-1] > 0 else np.zeros(2, dtype=np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        if obs[-1] > 0:  # the tip's stack has blocks: its x, y as the action spans the field
            self.xy = np.asarray(obs[-4:-2], dtype=np.float32)
        return np.array([self.xy[0], self.xy[1], -1.0, 0.0, 0.0, 0.0][:self.values], dtype=np.float32)

    def after(self, info: dict[str, Any]) -> None:
        return None


class GoalStackOracle(StackOracle):
    """The stack oracle for case A's goal env (``deepbuilder/BlockStackingGoal*``, a ``Dict`` observation): every
    drop at the goal's x, y (``desired_goal``'s first two values, normalised as the action spans the field), the
    least clearance, the block straight."""

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.xy = np.asarray(obs["desired_goal"][:2], dtype=np.float32)

    def act(self, obs: Any) -> np.ndarray:
        self.xy = np.asarray(obs["desired_goal"][:2], dtype=np.float32)
        return np.array([self.xy[0], self.xy[1], -1.0, 0.0, 0.0, 0.0], dtype=np.float32)


class AsModel:
    """A :class:`Policy` as :func:`agent.evaluate.evaluate` plays a model: ``predict`` for the action, and the
    hooks ``on_reset`` / ``on_step`` that let a scripted policy read the reset's and each step's info."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def on_reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.policy.reset(obs, info)

    def on_step(self, info: dict[str, Any]) -> None:
        self.policy.after(info)

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return self.policy.act(obs), None


def oracle_for(case: Case, env: Any) -> Policy | None:
    """The case's scripted oracle for ``env`` (an env made with the run's kwargs), or None where it cannot read
    the state it needs: case B's needs the structure-relative pose action, case A's that too and the tip
    observation (``observe="heights+tip"``)."""
    base = env.unwrapped
    if case.name == "b":
        cfg = base.scene_cfg
        if not (cfg.action_mode == "pose" and cfg.pose_height == "structure"):
            return None
        return BlockAimOracle(cfg) if getattr(base, "aim", "field") == "block" else PrintOracle(cfg)
    config = getattr(base, "config", None) or {}
    relative = config.get("action_mode") == "pose" and config.get("pose_height") == "structure"
    if relative and hasattr(base, "compute_reward"):  # the goal env: its goal, not the tallest stack
        return GoalStackOracle()
    if not (relative and getattr(base, "observe", "") == "heights+tip"):
        return None
    return StackOracle(int(base.action_space.shape[0]))


def play(env: Any, policy: Policy, seed: int) -> dict[str, Any]:
    """One episode of ``policy`` from the reset of ``seed``; the env's ``info["play"]``."""
    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy.act(obs))
        policy.after(info)
        done = terminated or truncated
    return dict(info.get("play", {}))


def rows_of(env: Any, policy: Policy, seeds: Sequence[int], case: Case) -> list[dict[str, Any]]:
    """The case's evaluation row of one play per seed (``episode`` and ``seed`` first)."""
    return [{"episode": k, "seed": s, **case.eval_row(play(env, policy, s))} for k, s in enumerate(seeds)]


@dataclass(frozen=True)
class CemResult:
    action: np.ndarray
    score: float
    #: per iteration: the mean score of its population and the best so far
    history: tuple[tuple[float, float], ...]


def best_constant(env: Any, case: Case, seeds: Sequence[int], score: str, *, size: int, iterations: int = 5,
                  population: int = 12, elite: int = 3, seed: int = 0,
                  progress: Callable[[int, float, float], None] | None = None,
                  policy_of: Callable[[np.ndarray], Policy] = ConstantPolicy) -> CemResult:
    """The best constant action by the cross-entropy method: ``population`` constant actions a round drawn from a
    Gaussian over ``[-1, 1]^size`` (clipped), each played on every one of ``seeds`` (training seeds, not the
    held-out ones) and scored by the mean of the evaluation column ``score``; the ``elite`` best refit the Gaussian.
    The centre of the box starts the search, and the best action seen is returned. ``policy_of`` plays a
    candidate (e.g. :class:`RelativeConstantPolicy`: a constant in an anchored actor's frame)."""
    rng = np.random.default_rng(seed)
    mean, std = np.zeros(size), np.full(size, 0.6)
    best_a, best_s = np.zeros(size), -np.inf
    history = []
    for it in range(iterations):
        cands = np.clip(rng.normal(mean, std, (population, size)), -1.0, 1.0)
        if it == 0:
            cands[0] = 0.0
        scores = np.array([np.mean([r[score] for r in rows_of(env, policy_of(a), seeds, case)])
                           for a in cands])
        order = np.argsort(-scores)
        if scores[order[0]] > best_s:
            best_a, best_s = cands[order[0]].copy(), float(scores[order[0]])
        top = cands[order[:elite]]
        mean, std = top.mean(axis=0), np.maximum(top.std(axis=0), 0.05)
        history.append((float(scores.mean()), best_s))
        if progress is not None:
            progress(it, float(scores.mean()), best_s)
    return CemResult(best_a.astype(np.float32), best_s, tuple(history))


def sweep_positions(cfg: Any, grid: int) -> list[tuple[float, float]]:
    """``grid`` x ``grid`` block positions (x, y; m) over the field, as far out as a block's circumscribed circle
    lets it stand inside."""
    (cx, cy), (sx, sy) = cfg.field_center, cfg.field_size
    half = float(np.hypot(*cfg.block_size[:2])) / 2
    xs = np.linspace(cx - sx / 2 + half, cx + sx / 2 - half, grid)
    ys = np.linspace(cy - sy / 2 + half, cy + sy / 2 - half, grid)
    return [(float(x), float(y)) for x in xs for y in ys]


def block_sweep(make_env: Callable[[list[tuple[float, float, float]]], Any], policies: Sequence[Policy],
                positions: Sequence[tuple[float, float]], case: Case, seed: int) -> dict[str, list[dict[str, Any]]]:
    """Per policy, one play with a single initial block at each of ``positions`` (the start otherwise the same:
    ``seed``): its evaluation row with the block's ``x``, ``y``. ``make_env(block_positions)`` makes the env."""
    out: dict[str, list[dict[str, Any]]] = {p.name: [] for p in policies}
    for x, y in positions:
        env = make_env([(x, y, 0.0)])
        try:
            for p in policies:
                out[p.name].append({"x": x, "y": y, **case.eval_row(play(env, p, seed))})
        finally:
            env.close()
    return out
