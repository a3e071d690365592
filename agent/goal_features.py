"""A goal-conditioned learner that reads the goal map where it acts (``deepbuilder train --goal-features``).

Why: the printing goal env's goals are 16 x 16 height maps (:mod:`agent.envs.goal_printing`). A brief is met by
printing where the desired map asks for height and the achieved map lacks it, a few centimetres wide. A plain
critic sees ``[observation, achieved, desired, action]`` (775 inputs) and must learn "the action's x, y falls on
a lacking cell" itself; issue 30 measured how badly a plain MLP critic resolves an aim of a few cm among hundreds
of inputs (``agent.critic_features``), and 300-play pilots met no brief with or without HER.

What this adds, computed inside the networks from the observation dict, so that Hindsight Experience Replay's
relabelled goals get their own features (nothing is stored with a transition):

* the *lack* ``l = max(desired - achieved, 0)`` over the required cells (``desired > 0``), ``(B, k)`` in units of
  the play volume's height;
* for the actor and the critic (:class:`GoalFeaturesExtractor`): the lack's centroid ``c`` (x, y in the pose
  action's field units), its total and its largest value, and whether anything lacks;
* for the critic only (:class:`GoalLookupCritic`): at the action's x, y ``a``, the lack and the requirement read
  through a Gaussian window of one cell (``sum_i w_i l_i``, ``w = softmax(-|a - p_i|^2 / s^2)``), the distance
  to the nearest lacking cell, and ``a - c`` with its norm.

The action stays absolute (the pose action's first two values are x, y over the field), so the baselines are the
same and a relabelled transition keeps its meaning. With ``goal_anchor`` (SAC) the actor's x, y mean is offset by
the lack's centroid (:class:`AnchoredActor`, :mod:`agent.goal_anchor`): it outputs an aim in the goal's frame, the
action it stores still absolute. SB3's SAC and TD3 only (HER is SB3's here).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac import policies as sac_policies
from stable_baselines3.td3 import policies as td3_policies

from agent.goal_anchor import ANCHOR_CLIP

#: features the extractor appends to the flattened dict: the lack's centroid x, y, its total, largest, any
N_SUMMARY = 5
#: features the critic appends: the windowed lack and requirement, the nearest lacking cell, a - c (2), |a - c|
N_LOOKUP = 6
KEYS = ("observation", "achieved_goal", "desired_goal")


def lack(obs: dict[str, th.Tensor]) -> tuple[th.Tensor, th.Tensor]:
    """``(lack, required)``, each ``(B, k)`` float: ``max(desired - achieved, 0)`` on the required cells, and the
    required cells' mask (``desired > 0``)."""
    desired, achieved = obs["desired_goal"], obs["achieved_goal"]
    req = (desired > 0).to(desired.dtype)
    return th.clamp(desired - achieved, min=0.0) * req, req


def summary(obs: dict[str, th.Tensor], cells: th.Tensor) -> th.Tensor:
    """``(B, 5)``: the lack's centroid x, y (field units; the field's centre when nothing lacks), its total, its
    largest value, and 1 when anything lacks. ``cells`` ``(k, 2)``: the cells' x, y in field units."""
    short, _ = lack(obs)
    total = short.sum(dim=1, keepdim=True)
    centroid = (short @ cells) / th.clamp(total, min=1e-6)
    return th.cat([centroid, total, short.max(dim=1, keepdim=True).values, (total > 0).to(total.dtype)], dim=1)


def lookup(obs: dict[str, th.Tensor], actions: th.Tensor, cells: th.Tensor, sigma: float) -> th.Tensor:
    """``(B, 6)``: the goal read at the action's x, y (``actions[:, :2]``, field units): the lack and the
    requirement through a Gaussian window of width ``sigma`` (field units), the distance to the nearest lacking
    cell (0 when none lacks), and ``a - c``, ``|a - c|`` with ``c`` the lack's centroid."""
    short, req = lack(obs)
    a = actions[:, :2]
    d2 = ((a[:, None, :] - cells[None, :, :]) ** 2).sum(dim=-1)  # (B, k)
    w = th.softmax(-d2 / sigma**2, dim=1)
    lacking = short > 0
    nearest = th.where(lacking, d2, th.full_like(d2, float("inf"))).min(dim=1).values
    nearest = th.sqrt(th.where(th.isfinite(nearest), nearest, th.zeros_like(nearest)) + 1e-9)
    total = short.sum(dim=1, keepdim=True)
    d = a - (short @ cells) / th.clamp(total, min=1e-6)
    return th.cat([(w * short).sum(1, keepdim=True), (w * req).sum(1, keepdim=True), nearest[:, None], d,
                   th.linalg.vector_norm(d, dim=1, keepdim=True)], dim=1)


class GoalFeaturesExtractor(BaseFeaturesExtractor):
    """The goal env's dict flattened (``observation``, ``achieved_goal``, ``desired_goal``) with the lack's
    :func:`summary` appended: ``(B, n_obs + 2 k + 5)``; with ``lack_map`` the lack's ``k`` cells after it."""

    cells: th.Tensor

    def __init__(self, observation_space: spaces.Dict, cells: Sequence[Sequence[float]],
                 lack_map: bool = False) -> None:
        missing = [key for key in KEYS if key not in observation_space.spaces]
        if missing:
            raise ValueError(f"expected a goal env's observation with {', '.join(KEYS)}, got keys "
                             f"{sorted(observation_space.spaces)}")
        sizes = [int(observation_space.spaces[key].shape[0]) for key in KEYS]  # type: ignore[index]
        if sizes[1] != sizes[2] or len(cells) != sizes[2]:
            raise ValueError(f"expected goal maps of one cell per x, y ({len(cells)} cells), got achieved "
                             f"{sizes[1]} and desired {sizes[2]} values")
        self.lack_map = bool(lack_map)
        super().__init__(observation_space, features_dim=sum(sizes) + N_SUMMARY + (sizes[2] if lack_map else 0))
        self.register_buffer("cells", th.as_tensor(cells, dtype=th.float32))

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        flat = [observations[key].flatten(start_dim=1) for key in KEYS]
        extra = [lack(observations)[0]] if self.lack_map else []
        return th.cat([*flat, summary(observations, self.cells), *extra], dim=1)


class GoalLookupCritic(ContinuousCritic):
    """SB3's continuous critic with the goal read at the action (:func:`lookup`) between the features and the
    action: each Q-network sees ``[features, lookup(obs, a), a]``."""

    cells: th.Tensor

    def __init__(self, features_dim: int, cells: Sequence[Sequence[float]], sigma: float, **kwargs: Any) -> None:
        super().__init__(features_dim=features_dim + N_LOOKUP, **kwargs)
        self.sigma = float(sigma)
        self.register_buffer("cells", th.as_tensor(cells, dtype=th.float32))

    def _input(self, obs: dict[str, th.Tensor], actions: th.Tensor, grad: bool) -> th.Tensor:
        with th.set_grad_enabled(grad):
            features = self.extract_features(obs, self.features_extractor)
        return th.cat([features, lookup(obs, actions, self.cells, self.sigma), actions], dim=1)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        x = self._input(obs, actions, th.is_grad_enabled() and not self.share_features_extractor)  # type: ignore[arg-type]
        return tuple(q_net(x) for q_net in self.q_networks)

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.q_networks[0](self._input(obs, actions, False))  # type: ignore[arg-type]


class AnchoredActor(sac_policies.Actor):
    """SB3's SAC actor acting in the goal's frame (``--goal-anchor``, :mod:`agent.goal_anchor`): the x, y
    pre-squash mean offset by ``atanh(clip(c))``, ``c`` the lack's centroid of :func:`summary`."""

    cells: th.Tensor

    def __init__(self, *args: Any, cells: Sequence[Sequence[float]], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.register_buffer("cells", th.as_tensor(cells, dtype=th.float32))

    def get_action_dist_params(self, obs: Any) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        mean, log_std, kwargs = super().get_action_dist_params(obs)
        c = th.clamp(summary(obs, self.cells)[:, :2], -ANCHOR_CLIP, ANCHOR_CLIP)
        return th.cat([mean[:, :2] + th.atanh(c), mean[:, 2:]], dim=1), log_std, kwargs


class _GoalPolicyMixin:
    """Before an SB3 policy class: the :class:`GoalFeaturesExtractor` by default, make_critic builds a
    :class:`GoalLookupCritic`, and with ``goal_anchor`` (SAC) make_actor an :class:`AnchoredActor`;
    ``goal_cells``, ``goal_sigma``, ``goal_lack_map`` and ``goal_anchor`` survive save and load (a model saved
    before one of them loads without it)."""

    goal_cells: list[list[float]]
    goal_sigma: float
    goal_lack_map: bool
    goal_anchor: bool

    def __init__(self, *args: Any, goal_cells: Sequence[Sequence[float]], goal_sigma: float,
                 goal_lack_map: bool = False, goal_anchor: bool = False, **kwargs: Any) -> None:
        self.goal_cells, self.goal_sigma = [list(map(float, c)) for c in goal_cells], float(goal_sigma)
        self.goal_lack_map, self.goal_anchor = bool(goal_lack_map), bool(goal_anchor)
        kwargs.setdefault("features_extractor_class", GoalFeaturesExtractor)
        kwargs.setdefault("features_extractor_kwargs", {"cells": self.goal_cells, "lack_map": self.goal_lack_map})
        super().__init__(*args, **kwargs)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> ContinuousCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)  # type: ignore[attr-defined]
        critic = GoalLookupCritic(**kwargs, cells=self.goal_cells, sigma=self.goal_sigma)
        return critic.to(self.device)  # type: ignore[attr-defined]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()  # type: ignore[misc]
        data.update(goal_cells=self.goal_cells, goal_sigma=self.goal_sigma, goal_lack_map=self.goal_lack_map,
                    goal_anchor=self.goal_anchor)
        return data


class GoalSACPolicy(_GoalPolicyMixin, sac_policies.MultiInputPolicy):
    """SB3's SAC MultiInputPolicy reading the goal maps (:class:`_GoalPolicyMixin`)."""

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> sac_policies.Actor:
        if not self.goal_anchor:
            return super().make_actor(features_extractor)
        kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return AnchoredActor(**kwargs, cells=self.goal_cells).to(self.device)


class GoalTD3Policy(_GoalPolicyMixin, td3_policies.MultiInputPolicy):
    """SB3's TD3 MultiInputPolicy reading the goal maps (:class:`_GoalPolicyMixin`; no anchor: its actor squashes
    inside its network)."""

    def __init__(self, *args: Any, goal_anchor: bool = False, **kwargs: Any) -> None:
        if goal_anchor:
            raise ValueError("expected --algo sac with --goal-anchor (SAC's actor squashes after its mean), got td3")
        super().__init__(*args, **kwargs)


POLICIES: dict[str, type] = {"sac": GoalSACPolicy, "td3": GoalTD3Policy}


def policy(algo: str, cells: Sequence[Sequence[float]], sigma: float, lack_map: bool = False, anchor: bool = False
           ) -> tuple[type, dict[str, Any]]:
    """The policy class and its extra ``policy_kwargs`` for ``algo`` (sac or td3; the anchor sac only); a
    ValueError otherwise."""
    if algo not in POLICIES:
        raise ValueError(f"expected --algo sac or td3 with --goal-features (SB3's, as HER), got {algo}")
    if anchor and algo != "sac":
        raise ValueError(f"expected --algo sac with --goal-anchor (SAC's actor squashes after its mean), got {algo}")
    extra: dict[str, Any] = {"goal_cells": cells, "goal_sigma": sigma, "goal_lack_map": lack_map}
    if anchor:
        extra["goal_anchor"] = True
    return POLICIES[algo], extra
