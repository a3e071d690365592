"""The action chosen by the model's own critic (:class:`agent.critic_select.CriticSelect`): on sbx and sb3 SAC models
the choice is rated at least as high as the actor's mean by the critic, stays in the box and repeats with the seed;
with a critic whose optimum is known it lands there from an actor aiming off; a sample passes through."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from agent import learners
from agent.critic_select import CriticSelect, critic_values


class AimEnv(gym.Env):
    """One step a play: a target x, y in the observation; reward 1 - the aim's distance."""

    observation_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
    action_space = spaces.Box(-2.0, 2.0, (2,), np.float32)  # not [-1, 1]: the choice is scaled and unscaled

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._o = self.np_random.uniform(-0.8, 0.8, 4).astype(np.float32)
        return self._o.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self._o.copy(), 1.0 - float(np.linalg.norm(np.asarray(action) - self._o[:2])), True, False, {}


def _model(backend: str) -> Any:
    model = learners.algo_class(backend, "sac")("MlpPolicy", AimEnv(), learning_starts=10, seed=0, verbose=0,
                                                batch_size=16, policy_kwargs={"net_arch": [16, 16]})
    model.learn(40)
    return model


@pytest.mark.parametrize("backend", ["sbx", "sb3"])
def test_the_choice_is_rated_no_lower_than_the_mean_stays_in_the_box_and_repeats(backend: str) -> None:
    model = _model(backend)
    obs = AimEnv().reset(seed=1)[0]
    mean = model.predict(obs, deterministic=True)[0]
    pick = CriticSelect(model, candidates=32, sigma=0.3, iterations=2, seed=5)
    chosen = pick.predict(obs)[0]
    assert chosen.shape == mean.shape and np.all(np.abs(chosen) <= 2.0)
    q_mean, q_chosen = critic_values(model, obs, model.policy.scale_action(np.stack([mean, chosen])))
    assert q_chosen >= q_mean - 1e-5 and pick.last_gain == pytest.approx(q_chosen - q_mean, abs=1e-4)
    assert np.array_equal(CriticSelect(model, 32, 0.3, 2, seed=5).predict(obs)[0], chosen)
    pick.last_gain = -1.0
    assert pick.predict(obs, deterministic=False)[0].shape == mean.shape
    assert pick.last_gain == -1.0  # the model's own sample: no choice made


class KnownCritic(torch.nn.Module):
    """Twin Qs that peak where the (scaled) action is 0.5, 0.5, whatever the observation."""

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        q = -((actions - 0.5) ** 2).sum(dim=1, keepdim=True)
        return q, q + 1.0


def test_a_critic_with_a_known_optimum_is_followed_from_an_actor_aiming_off() -> None:
    model = _model("sb3")
    model.critic = KnownCritic()
    obs = AimEnv().reset(seed=2)[0]
    mean = model.policy.scale_action(model.predict(obs, deterministic=True)[0])
    chosen = model.policy.scale_action(CriticSelect(model, candidates=64, sigma=0.5, iterations=4).predict(obs)[0])
    assert np.linalg.norm(chosen - 0.5) < 0.1 < np.linalg.norm(mean - 0.5), (mean, chosen)


def test_bad_settings_and_a_model_without_a_critic_are_refused() -> None:
    with pytest.raises(ValueError, match="expected candidates >= 1"):
        CriticSelect(_model("sb3"), candidates=0)

    class NoCritic:
        policy = None

    with pytest.raises(TypeError, match="expected an actor-critic model"):
        critic_values(NoCritic(), np.zeros(4, np.float32), np.zeros((2, 2), np.float32))
    with pytest.raises(TypeError, match="expected an actor-critic model"):
        CriticSelect(NoCritic())
