"""SAC's pre-tanh mean penalty (``--mean-reg``, :mod:`agent.mean_reg`) on a task whose best action lies past the
action box's bound: without it the actor's mean runs on beyond tanh's active range; with it the mean is held back,
while the action still points at the bound. Real sbx training, a one-step env (no simulation needed)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from agent import learners


class EdgeEnv(gym.Env):
    """One step a play; the reward is the first action value, so the best action is its bound +1."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        return np.zeros(2, np.float32), float(action[0]), True, False, {}


def _pre_tanh_mean(coef: float) -> np.ndarray:
    cls = learners.algo_class("sbx", "sac", coef)
    model = cls("MlpPolicy", EdgeEnv(), learning_starts=50, seed=0, verbose=0, ent_coef=0.01, batch_size=64,
                learning_rate=3e-3, policy_kwargs={"net_arch": [32, 32]})
    model.learn(3000)
    dist = model.policy.actor.apply(model.policy.actor_state.params, np.zeros((1, 2), np.float32))
    return np.asarray(dist.distribution.mode())[0]


def test_the_penalty_holds_the_mean_inside_tanhs_range() -> None:
    plain, held = _pre_tanh_mean(0.0), _pre_tanh_mean(0.1)
    assert plain[0] > 2.2, plain  # past the bound: tanh'(2.2) < 0.05
    assert held[0] < plain[0] - 0.5, (held, plain)
    assert np.tanh(held[0]) > 0.85, held  # and the action still goes to the bound


def test_one_class_per_coefficient_and_only_for_sbx_sac() -> None:
    assert learners.algo_class("sbx", "sac", 1e-3) is learners.algo_class("sbx", "sac", 1e-3)
    assert learners.algo_class("sbx", "sac", 0.0) is not learners.algo_class("sbx", "sac", 1e-3)
    with pytest.raises(ValueError, match="backend sbx and algo sac"):
        learners.algo_class("sb3", "sac", 1e-3)
    with pytest.raises(ValueError, match="backend sbx and algo sac"):
        learners.algo_class("sbx", "td3", 1e-3)
