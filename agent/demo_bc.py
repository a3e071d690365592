"""SAC (SB3) whose actor also clones the planner's demonstrations where its critic rates them higher (``train
--demo-bc COEF``; issue 35).

Why: planned plays in the replay buffer alone (:mod:`agent.demos`) leave the actor to find the demonstrated
actions through the critic's gradient, which issue 30 measured to be flat at the few centimetres a print beside
another needs. Nair et al. (2018, "Overcoming exploration in reinforcement learning with demonstrations") add a
behaviour-cloning loss on the demonstrations with a *Q-filter*: a demonstrated action is cloned only in states where
the critic values it above the actor's own, so that the policy can outgrow a poor demonstration. Here the actor loss
of every gradient step is

    E_batch[ alpha * log pi(a | s) - min_i Q_i(s, a) ]
      + coef * E_demo[ 1{ min_i Q_i(s_d, a_d) > min_i Q_i(s_d, mu(s_d)) } * |mu(s_d) - a_d|^2 ]

with ``mu(s)`` the actor's deterministic (squashed mean) action, ``(s_d, a_d)`` a batch of the demonstrations as
planned (their own goals, not relabelled) and ``|.|^2`` summed over the action's values. The critic's and the entropy
coefficient's updates are SAC's. ``coef`` 0 is SB3's SAC. The demonstrations are not saved with the model; a resumed
run loads them again from its ``buffer``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from agent.demos import Episodes


class DemoBCSAC(SAC):
    """SB3's SAC with the Q-filtered cloning term above (``demo_bc`` its coefficient, ``demo_batch`` the
    demonstrations per gradient step); :meth:`set_demos` before :meth:`learn`."""

    def __init__(self, *args: Any, demo_bc: float = 0.0, demo_batch: int = 32, **kwargs: Any) -> None:
        if not demo_bc >= 0:
            raise ValueError(f"expected a cloning coefficient >= 0, got {demo_bc}")
        if demo_batch < 1:
            raise ValueError(f"expected demonstrations per gradient step >= 1, got {demo_batch}")
        self.demo_bc, self.demo_batch = float(demo_bc), int(demo_batch)
        self._demo_obs: dict[str, th.Tensor] | None = None
        self._demo_actions: th.Tensor | None = None
        super().__init__(*args, **kwargs)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_demo_obs", "_demo_actions"]

    def set_demos(self, data: Episodes) -> None:
        """The demonstrations to clone (their observations as the policy sees them, with their own goals)."""
        self._demo_obs = {k: th.as_tensor(v, device=self.device) for k, v in data.obs.items()}
        self._demo_actions = th.as_tensor(data.actions, device=self.device)

    def _clone_loss(self) -> tuple[th.Tensor, float]:
        """The Q-filtered cloning loss on a batch of demonstrations, and the share of it the filter kept."""
        assert self._demo_obs is not None and self._demo_actions is not None
        n = len(self._demo_actions)
        idx = th.as_tensor(np.random.randint(0, n, size=min(self.demo_batch, n)), device=self.device)
        obs = {k: v[idx] for k, v in self._demo_obs.items()}
        demo_a = self._demo_actions[idx]
        mu = self.actor(obs, deterministic=True)
        with th.no_grad():
            q_demo = th.min(th.cat(self.critic(obs, demo_a), dim=1), dim=1).values
            q_mu = th.min(th.cat(self.critic(obs, mu), dim=1), dim=1).values
            keep = (q_demo > q_mu).to(mu.dtype)
        return (keep * ((mu - demo_a) ** 2).sum(dim=1)).mean(), float(keep.mean())

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        """SAC's updates (entropy coefficient, critic, actor, targets), the actor's loss with the cloning term."""
        if self.demo_bc == 0 or self._demo_obs is None:
            super().train(gradient_steps, batch_size)
            return
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers.append(self.ent_coef_optimizer)
        self._update_learning_rate(optimizers)
        logs: dict[str, list[float]] = {"actor_loss": [], "critic_loss": [], "ent_coef": [], "clone_loss": [],
                                        "clone_kept": []}
        for step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            actions_pi, log_prob = self.actor.action_log_prob(data.observations)
            log_prob = log_prob.reshape(-1, 1)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = th.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_loss = -(self.log_ent_coef * (log_prob + self.target_entropy).detach()).mean()
                self.ent_coef_optimizer.zero_grad()
                ent_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef = self.ent_coef_tensor
            with th.no_grad():
                next_a, next_log_prob = self.actor.action_log_prob(data.next_observations)
                next_q = th.min(th.cat(self.critic_target(data.next_observations, next_a), dim=1), dim=1,
                                keepdim=True).values - ent_coef * next_log_prob.reshape(-1, 1)
                target = data.rewards + (1 - data.dones) * discounts * next_q
            critic_loss = 0.5 * sum(F.mse_loss(q, target) for q in self.critic(data.observations, data.actions))
            assert isinstance(critic_loss, th.Tensor)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            q_pi = th.min(th.cat(self.critic(data.observations, actions_pi), dim=1), dim=1, keepdim=True).values
            clone, kept = self._clone_loss()
            actor_loss = (ent_coef * log_prob - q_pi).mean() + self.demo_bc * clone
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            if step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
            for key, value in (("actor_loss", actor_loss.item()), ("critic_loss", critic_loss.item()),
                               ("ent_coef", ent_coef.item()), ("clone_loss", clone.item()), ("clone_kept", kept)):
                logs[key].append(value)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for key, values in logs.items():
            self.logger.record(f"train/{key}", float(np.mean(values)))
