"""Reward shaping for block stacking: a documented, replaceable function of the step info.

The scene measures; the client decides what is good. :func:`shaped_reward` turns one step's
:class:`~agent.envs.scene_api.StepInfo` into a scalar with the paper's published constants
(section 3.1.4) as defaults::

    r = p_col                                            if the action collided (or was unreachable)
    r = r_prox + p_collapse + r_ctrl + p_stuck + r_growth   otherwise

* ``p_col = -0.25`` and nothing else on collision.
* ``r_prox``: up to 0.15 for a short TCP-to-tower-tip distance, normalised over 0.12-0.8 m.
* ``p_collapse = -0.05`` when the tower shrank.
* ``r_ctrl``: up to 0.15, the mean of a distance term (TCP-block, 0.12-0.4 m) and a
  quaternion-angle term (TCP-block shortest arc, 0.3-0.8 rad), each scaled to [0, 0.15].
* ``p_stuck = -0.05`` when the block stayed in the gripper; a stuck block earns no ``r_ctrl`` (it rests
  at the TCP by construction: the control terms would pay for the fault).
* ``r_growth = +0.7`` when the tower grew: by default the tallest connected stack on the play field gained
  a block (``growth_measure="stack"``, the scene's ``grew``); ``"height"`` pays for a higher top instead
  (``height_grew``). Blocks off the field or on the block source never grow a tower in either measure.
  ``growth_per_level`` (0 in the paper) adds that much per level of the stack above the first, so that a block
  on a tall stack pays more than one on the table (the ``stack`` preset: 0.35).
* ``spare_drops`` (off in the paper, which has no success): see :func:`spare_drops_bonus`.
* ``collapse_refund`` (off in the paper): when the tallest stack lost levels, the step also gives back the growth
  those levels earned (``growth`` plus their level's ``growth_per_level``), so that a stack earns its growth once
  per level held, not once per time built. Without it a learner games the growth term: SAC with the tip
  observation knocks its stack down (-0.05) and builds it again (+0.7 a level), 10.7 growths per play for a final
  stack of 4.5, and out-earns every scripted stacking policy (``bench/case_a_scripted.py``). The ``net`` preset is
  the paper's constants with it. The ``tall`` preset adds ``growth_per_level`` 0.35 to it: with ``net`` a
  learner settled on 3-block stacks and spread the other drops (its training return 6.1, the return of a
  script that does so; an 11-block stack earns 11 with a play ended there), because under its own sampling noise a
  tall stack rarely survives; with ``tall`` the 11-block stack earns 30 against the low script's 8
  (``bench/case_a_noise.py --reward tall``), and a knocked-down level still gives back what it earned.

The angle term uses the scene's TCP-block angle, which is taken up to the block's symmetry (a square block
turned 90 deg about its vertical axis is the same block).

The range is -0.25 (collision) to 1.0 (0.15 + 0.15 + 0.7) with the paper's constants.

Direction of the shaped terms -- a decision: the paper's printed formulas,
``0.15 * (clip(d) - d_min) / (d_max - d_min)``, *grow* with the distance, but its text says a
SHORT distance is rewarded ("dropping new blocks close to the currently existing tower tip",
"came to rest in a pose that was close to the gripper and of similar orientation") and the
authors' code agrees with the text. We follow the text and the code: NEARER earns more, i.e.
``0.15 * (d_max - clip(d)) / (d_max - d_min)``.

To use another shaping, pass any ``Callable[[StepInfo], RewardTerms]`` as the env's
``reward_fn`` (or a :class:`RewardParams` with other constants).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal, TypeVar

from agent.envs.scene_api import StepInfo

P = TypeVar("P")


@dataclass(frozen=True)
class RewardParams:
    """The constants of the shaping; defaults are the paper's (case study A)."""

    collision: float = -0.25
    prox_max: float = 0.15
    prox_d_min: float = 0.12
    prox_d_max: float = 0.8
    collapse: float = -0.05
    ctrl_max: float = 0.15
    ctrl_d_min: float = 0.12
    ctrl_d_max: float = 0.4
    ctrl_q_min: float = 0.3
    ctrl_q_max: float = 0.8
    stuck: float = -0.05
    growth: float = 0.7
    #: what counts as growth: the tallest stack gained a block ("stack"), or the top rose ("height")
    growth_measure: Literal["stack", "height"] = "stack"
    #: added to ``growth`` per level of the grown stack above the first (0: the paper)
    growth_per_level: float = 0.0
    #: levels the tallest stack lost give back the growth they earned (False: the paper)
    collapse_refund: bool = False
    #: at a success (the env's ``success_stack``), pay for each drop the play has left what a drop's shaping pays at
    #: most without growth (``prox_max + ctrl_max``), so that ending the play early never pays less than spending
    #: the spare drops elsewhere (False: nothing; the env adds it, :func:`spare_drops_bonus`)
    spare_drops: bool = False


PAPER = RewardParams()
#: named presets: the paper's constants, and the paper's with a growth that rises with the stack's level
PRESETS: dict[str, RewardParams] = {"paper": PAPER, "stack": RewardParams(growth_per_level=0.35),
                                    "net": RewardParams(collapse_refund=True),
                                    "tall": RewardParams(growth_per_level=0.35, collapse_refund=True)}


def params_from(spec: str | Mapping[str, Any] | P, presets: Mapping[str, P], cls: type[P]) -> P:
    """The constants of a preset name (a key of ``presets``), of a mapping of ``cls`` fields (over the ``"paper"``
    preset's; a ``"preset"`` key picks the base), or ``spec`` itself. Shared by both cases' rewards."""
    if isinstance(spec, cls):
        return spec
    if isinstance(spec, str):
        if spec not in presets:
            raise ValueError(f"expected a reward preset among {sorted(presets)}, got {spec!r}")
        return presets[spec]
    values = dict(spec)  # type: ignore[arg-type]
    base = params_from(str(values.pop("preset", "paper")), presets, cls)
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - names)
    if unknown:
        raise ValueError(f"expected reward fields among {sorted(names)}, got {unknown}")
    return cls(**{**asdict(base), **values})  # type: ignore[call-overload]


def reward_params(spec: str | Mapping[str, Any] | RewardParams) -> RewardParams:
    """The constants of a preset name (:data:`PRESETS`), of a mapping of :class:`RewardParams` fields (over the
    paper's; a ``"preset"`` key picks the base), or ``spec`` itself."""
    return params_from(spec, PRESETS, RewardParams)


@dataclass(frozen=True)
class RewardTerms:
    """The reward of one step and its parts (all zero but ``collision`` after a collision)."""

    total: float
    collision: float = 0.0
    proximity: float = 0.0
    collapse: float = 0.0
    control: float = 0.0
    stuck: float = 0.0
    growth: float = 0.0
    #: at a success, what the drops left would have paid at most (:attr:`RewardParams.spare_drops`)
    spare: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


RewardFn = Callable[[StepInfo], RewardTerms]


def nearer_is_better(d: float, d_min: float, d_max: float, scale: float) -> float:
    """``scale`` at ``d <= d_min``, 0 at ``d >= d_max``, linear in between (the text's direction)."""
    if d_max <= d_min:
        raise ValueError(f"expected d_max > d_min, got d_min={d_min}, d_max={d_max}")
    clipped = min(max(d, d_min), d_max)
    return scale * (d_max - clipped) / (d_max - d_min)


def proximity_reward(tcp_tip_distance: float, p: RewardParams = PAPER) -> float:
    """Reward for a short distance between the TCP and the tower tip (m)."""
    return nearer_is_better(tcp_tip_distance, p.prox_d_min, p.prox_d_max, p.prox_max)


def control_reward(tcp_block_distance: float, tcp_block_angle: float, p: RewardParams = PAPER) -> float:
    """Mean of the distance (m) and quaternion-angle (rad) terms between the TCP and the resting block."""
    d_term = nearer_is_better(tcp_block_distance, p.ctrl_d_min, p.ctrl_d_max, p.ctrl_max)
    q_term = nearer_is_better(tcp_block_angle, p.ctrl_q_min, p.ctrl_q_max, p.ctrl_max)
    return 0.5 * (d_term + q_term)


def shaped_reward(info: StepInfo, p: RewardParams = PAPER) -> RewardTerms:
    """The paper's reward of one step (see the module doc for the terms and the direction)."""
    if info.collided:
        return RewardTerms(total=p.collision, collision=p.collision)
    prox = proximity_reward(info.tcp_tip_distance, p)
    ctrl = 0.0 if info.stuck else control_reward(info.tcp_block_distance, info.tcp_block_angle, p)
    collapse = p.collapse if info.collapsed else 0.0
    stuck = p.stuck if info.stuck else 0.0
    if p.growth_measure not in ("stack", "height"):
        raise ValueError(f"expected growth_measure 'stack' or 'height', got {p.growth_measure!r}")
    grew = info.grew if p.growth_measure == "stack" else info.height_grew
    growth = p.growth + p.growth_per_level * max(0, info.stack_blocks - 1) if grew and not info.stuck else 0.0
    if p.collapse_refund and info.stack_blocks < info.stack_blocks_before:
        growth -= level_growth(info.stack_blocks, info.stack_blocks_before, p)
    total = prox + collapse + ctrl + stuck + growth
    return RewardTerms(
        total=total, proximity=prox, collapse=collapse, control=ctrl, stuck=stuck, growth=growth
    )


def spare_drops_bonus(drops_left: int, p: RewardParams = PAPER) -> float:
    """What a success with ``drops_left`` drops of the play to go pays with ``p.spare_drops`` (0 without): the most
    that many drops could earn by the shaping without growth. Without it a play that ends at its success
    (``success_stack``) forgoes what its spare drops would earn elsewhere on the field -- up to 0.3 each --
    so that stacking 10 blocks, dropping the spare ones beside the stack and finishing last out-earns finishing
    now (1.2 + 0.99^9 * 4.5 against 4.5 with 9 drops to spare), and a learner's critic ranks a drop off the stack
    first (``bench/case_a_trace.py``)."""
    if drops_left < 0:
        raise ValueError(f"expected drops_left >= 0, got {drops_left}")
    return float(drops_left) * (p.prox_max + p.ctrl_max) if p.spare_drops else 0.0


def level_growth(low: int, high: int, p: RewardParams = PAPER) -> float:
    """What the growth term paid for the levels ``low + 1 .. high`` of a stack (level 1: the block on the table)."""
    return sum(p.growth + p.growth_per_level * (level - 1) for level in range(low + 1, high + 1))


def make_reward_fn(params: RewardParams = PAPER) -> RewardFn:
    """A reward function with other constants, e.g. ``make_reward_fn(RewardParams(growth=1.0))``."""

    def fn(info: StepInfo) -> RewardTerms:
        return shaped_reward(info, params)

    return fn
