"""The action a trained actor-critic's own critic rates best near its actor's (``--critic-select``; issues 30, 35).

A placing task's value is a narrow ridge: a block lands on the tip within a centimetre or falls beside it. An actor
trained by the critic's gradient drifts off such a ridge and is not led back (case A: the critic ranked the tip
0.5 above the actor's aim, 0.26 of the half field off it, and the actor stayed there). At action time the critic
can be asked directly, as QT-Opt does with the cross-entropy method over Q: :class:`CriticSelect` wraps a trained
SAC / TD3 / TQC model (sbx or sb3) and, for each observation, scores the actor's mean action and ``candidates``
around it by the critic (the lower of the twin Qs; TQC's quantiles averaged), refits a Gaussian to the best
tenth ``iterations`` times and returns the best action seen. The actor's mean is always a candidate, so the choice
is never rated below it by the critic; every candidate stays in the action box.

No new learning: the actor and the critic are the run's. A ``predict(obs, deterministic)`` like the model's, so
that :func:`agent.evaluate.evaluate`, :class:`agent.baselines.ModelPolicy` and :class:`~agent.baselines.StepOnFail`
take it. Candidates come from its own generator (``seed``): the same observations give the same actions.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: the share of the candidates a refit keeps (the elites)
ELITE_SHARE = 0.1


def critic_kind(model: Any) -> str:
    """``"sbx"`` (a JAX critic), ``"sb3"`` (a torch one); ``TypeError`` for a model without a critic this can read
    (CrossQ's wants batch statistics; a designed program, PPO have none)."""
    pol = getattr(model, "policy", None)
    if pol is not None and hasattr(pol, "qf_state"):
        if type(model).__name__ == "CrossQ":
            raise TypeError("expected an sbx SAC / TD3 / TQC critic, got CrossQ (its critic needs batch statistics)")
        return "sbx"
    if pol is not None and getattr(model, "critic", None) is not None:
        return "sb3"
    raise TypeError(f"expected an actor-critic model (SAC, TD3, TQC) with a critic, got {type(model).__name__}")


def critic_values(model: Any, obs: Any, actions: np.ndarray) -> np.ndarray:
    """The critic's value of each of ``actions : (n, act_dim)`` (the model's scaled action box, [-1, 1]) at one
    observation ``obs`` (an array, or a dict of arrays for a goal env): the lower twin Q, shape ``(n,)``.
    ``TypeError`` for a model without a critic it can read (CrossQ's wants batch statistics, PPO has none)."""
    pol, n = model.policy, len(actions)
    if critic_kind(model) == "sbx":
        batch = ({k: np.repeat(np.asarray(v)[None], n, 0) for k, v in obs.items()} if isinstance(obs, dict)
                 else np.repeat(np.asarray(obs)[None], n, 0))
        q = np.asarray(pol.qf.apply(pol.qf_state.params, batch, actions.astype(np.float32)))
        if q.ndim == 3:  # (critics, n, 1) or TQC's (critics, n, quantiles)
            q = q.mean(axis=-1)
        return q.min(axis=0).reshape(-1) if q.ndim > 1 else q.reshape(-1)
    import torch

    obs_t, _ = pol.obs_to_tensor(obs)
    if isinstance(obs_t, dict):
        obs_t = {k: v.expand(n, *v.shape[1:]) for k, v in obs_t.items()}
    else:
        obs_t = obs_t.expand(n, *obs_t.shape[1:])
    with torch.no_grad():
        qs = model.critic(obs_t, torch.as_tensor(actions, dtype=torch.float32, device=pol.device))
    return torch.cat(qs, dim=1).min(dim=1).values.cpu().numpy().reshape(-1)


class CriticSelect:
    """``model``'s action chosen by its critic among the actor's mean and ``candidates`` around it (module doc).

    ``sigma``: the first Gaussian's spread per action value (the scaled box's units: 1 is half its extent);
    ``iterations``: how many times it is refitted to the best :data:`ELITE_SHARE` of the candidates (each with
    ``candidates`` new ones). ``deterministic=False`` in :meth:`predict` returns the model's own sample: the
    selection is for the mean action."""

    def __init__(self, model: Any, candidates: int = 64, sigma: float = 0.1, iterations: int = 2,
                 seed: int = 0) -> None:
        if candidates < 1 or iterations < 1 or not sigma > 0:
            raise ValueError(f"expected candidates >= 1, iterations >= 1 and sigma > 0, got {candidates}, "
                             f"{iterations}, {sigma}")
        critic_kind(model)  # TypeError now, not at the first action
        self.model, self.candidates, self.sigma, self.iterations = model, candidates, sigma, iterations
        self.rng = np.random.default_rng(seed)
        self.observation_space, self.action_space = model.observation_space, model.action_space
        #: the critic's gain of the last choice over the actor's mean (reward units, >= 0)
        self.last_gain = 0.0

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        action, state = self.model.predict(obs, deterministic=deterministic)
        if not deterministic:
            return action, state
        pol = self.model.policy
        mean = np.asarray(pol.scale_action(np.asarray(action, dtype=np.float32)), dtype=np.float64).reshape(-1)
        best, best_q = mean, float(critic_values(self.model, obs, mean[None].astype(np.float32))[0])
        first_q, mu, sd = best_q, mean.copy(), np.full_like(mean, self.sigma)
        elites = max(1, round(ELITE_SHARE * self.candidates))
        for _ in range(self.iterations):
            cands = np.clip(mu + sd * self.rng.standard_normal((self.candidates, mean.size)), -1.0, 1.0)
            q = critic_values(self.model, obs, cands.astype(np.float32))
            top = np.argsort(q)[::-1][:elites]
            if q[top[0]] > best_q:
                best, best_q = cands[top[0]], float(q[top[0]])
            mu, sd = cands[top].mean(axis=0), np.maximum(cands[top].std(axis=0), 1e-3)
        self.last_gain = best_q - first_q
        out = pol.unscale_action(best.astype(np.float32))
        return np.asarray(out, dtype=np.float32).reshape(np.shape(action)), state
