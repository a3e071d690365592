"""An actor that acts in the goal's frame: its print's x, y anchored at where the goal still lacks height
(``deepbuilder train --goal-features --goal-anchor``; issue 35).

Why: the held-out canopy stands in the right third of the field, where no training brief put one. An actor whose
x, y output is absolute must extrapolate its aim there from inputs it never saw, and the learners of issue 35 did
not (0.15-0.45 against 0.55-0.70 on the training canopies' own held-out seeds). Here the actor's x, y pre-squash
mean is offset by the *lack's centroid* ``c`` (:func:`agent.goal_features.summary`, field units), so that a zero
output prints where the brief still needs material and what the network learns is an offset from there:

    mu_xy = atanh(clip(c, -C, C)) + f_xy(s),    a_xy = tanh(mu_xy + sigma * eps)

with ``C`` = :data:`ANCHOR_CLIP` (tanh's inverse stays finite), the other action values as SAC's. The anchor is
recomputed from each observation, so Hindsight Experience Replay's relabelled goals get their own (the stored
action stays absolute, and a relabelled transition keeps its meaning). A constant network output in this frame is
"print at a fixed offset from where it lacks": :class:`AnchoredConstantPolicy` plays it, so that the best such
constant (searched as the absolute one, :func:`agent.goal_baselines.best_constant_goal`) stands beside a learner
that uses it. SB3's SAC only (TD3's actor squashes inside its network); the actor is
:class:`agent.goal_features.AnchoredActor` (torch), this module numpy.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from agent.baselines import ANCHOR_CLIP, ConstantPolicy, shifted

__all__ = ["ANCHOR_CLIP", "AnchoredConstantPolicy", "anchored", "lack_centroid", "lack_shortfall"]


def lack_shortfall(obs: Mapping[str, Any]) -> np.ndarray:
    """``(k,)`` float64: what one goal observation still lacks per goal cell (``desired_goal`` less
    ``achieved_goal``, >= 0, and 0 where nothing is desired)."""
    desired = np.asarray(obs["desired_goal"], dtype=np.float64).reshape(-1)
    achieved = np.asarray(obs["achieved_goal"], dtype=np.float64).reshape(-1)
    return np.asarray(np.maximum(desired - achieved, 0.0) * (desired > 0))


def lack_centroid(obs: Mapping[str, Any], cells: np.ndarray) -> np.ndarray:
    """``(2,)`` float64: the lack's centroid x, y (field units) of one goal observation (``achieved_goal``,
    ``desired_goal`` ``(k,)``; ``cells`` ``(k, 2)``), as :func:`agent.goal_features.summary` computes it (0, 0 when
    nothing lacks)."""
    short = lack_shortfall(obs)
    total = float(short.sum())
    return np.asarray(short @ cells / max(total, 1e-6), dtype=np.float64)


def anchored(a: np.ndarray, centroid: np.ndarray) -> np.ndarray:
    """The absolute action of ``a`` ``(n,)`` in the goal's frame: x, y ``tanh(atanh(clip(c)) + atanh(a_xy))``, the
    rest as they are (a zero x, y prints at ``centroid``)."""
    out = np.array(a, dtype=np.float64)
    out[:2] = shifted(out[:2], centroid)
    return out.astype(np.float32)


class AnchoredConstantPolicy(ConstantPolicy):
    """A constant action in the goal's frame (:func:`anchored`): the print at a fixed offset from the lack's
    centroid of each observation (or from another ``anchor(obs, cells)``, ``(2,)`` field units), the other values
    fixed."""

    name = "constant in the goal's frame"

    def __init__(self, action: np.ndarray, cells: Sequence[Sequence[float]] | np.ndarray,
                 anchor: Callable[[Any, np.ndarray], np.ndarray] = lack_centroid) -> None:
        super().__init__(action)
        self.cells, self.anchor = np.asarray(cells, dtype=np.float64), anchor

    def act(self, obs: Any) -> np.ndarray:
        return anchored(super().act(obs), self.anchor(obs, self.cells))
