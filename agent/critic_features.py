"""SAC's critic (sbx) given the action relative to what the observation locates (``--critic-relative``).

Why: case A's variant (stacks already standing, issue 30) needs a drop within a few centimetres of the tallest
stack's tip, which the observation holds (``heights+tip``: its x, y normalised as the action's x, y). A plain MLP
critic sees ``[obs, action]`` and must learn ``action_xy - tip_xy`` itself, out of 150 inputs of which 144 are
heights. Fitted to the immediate rewards of a run's own replay buffer (13,200 transitions, the plan's 2,250
gradient steps at lr 1e-4), it values the tip and an aim 0.3 of the half field off it alike (0.298 vs 0.281,
``bench/critic_landscape.py``); given the differences and their norm as inputs, it gives 1.77 at the tip, 0.95
at 0.08 off and 0.12 at 0.3, as the data says (mean reward 2.0 within 0.02, 1.2 at 0.08-0.12, 0.15 beyond 0.4).
The actor's gradient toward precision comes only from that critic.

The critic's input becomes ``[obs, d, |d|, action]`` with ``d_k = action[a_k] - obs[o_k]`` for the configured
index pairs ``(o_k, a_k)`` (:mod:`agent.relative` names them per case) and one norm per object. Only the critic
changes: the action stays absolute (a constant action gains nothing, so the best-constant baseline is the same),
and the actor sees the observation as before.

``--actor-relative`` (:class:`AnchoredSquashedGaussianActor`) does the same for the actor: its pre-tanh mean of
action value ``a_k`` is offset by ``atanh(clip(obs[o_k]))``, so that a zero output drops on what the observation
locates (the tip) and the network learns an offset from it (the action stored stays absolute; its constant,
:class:`agent.baselines.RelativeConstantPolicy`, is a baseline of its own).

This module imports jax; :func:`agent.learners.algo_class` users ask for it only with pairs configured.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import flax.linen as nn
import jax.numpy as jnp
import tensorflow_probability.substrates.jax as tfp
from sbx.common.distributions import TanhTransformedDistribution
from sbx.common.policies import ContinuousCritic, Flatten, SquashedGaussianActor, VectorCritic

from agent.baselines import ANCHOR_CLIP

Pairs = tuple[tuple[int, int], ...]


def relative_features(obs: jnp.ndarray, action: jnp.ndarray, pairs: Pairs) -> jnp.ndarray:
    """``(..., n_obs + k + g)``: ``obs`` ``(..., n_obs)`` with ``d`` ``(..., k)`` and one norm per group ``(..., g)``
    appended, ``d_k = action[..., a_k] - obs[..., o_k]`` (in the action box's units: both normalised alike); a
    group is a run of pairs with distinct action indices (:func:`agent.relative.groups`: x, y of one object)."""
    from agent.relative import groups

    o = jnp.asarray([p[0] for p in pairs])
    a = jnp.asarray([p[1] for p in pairs])
    d = action[..., a] - obs[..., o]
    norms = [jnp.sqrt(jnp.sum(d[..., jnp.asarray(g)] ** 2, axis=-1, keepdims=True) + 1e-12)
             for g in groups([list(p) for p in pairs])]
    return jnp.concatenate([obs, d, *norms], axis=-1)


class RelativeVectorCritic(VectorCritic):
    """sbx's twin critic on ``[obs, d, |d|, action]`` (:func:`relative_features`); ``pairs`` ``((o, a), ...)``."""

    pairs: Pairs = ()

    @nn.compact
    def __call__(self, obs: jnp.ndarray, action: jnp.ndarray) -> jnp.ndarray:
        x = relative_features(obs, action, self.pairs) if self.pairs else obs
        vmap_critic = nn.vmap(
            ContinuousCritic,
            variable_axes={"params": 0},  # two critics, their own parameters
            split_rngs={"params": True, "dropout": True},
            in_axes=None,
            out_axes=0,
            axis_size=self.n_critics,
        )
        return vmap_critic(use_layer_norm=self.use_layer_norm, dropout_rate=self.dropout_rate,
                           net_arch=self.net_arch, activation_fn=self.activation_fn,
                           output_dim=self.output_dim)(x, action)


def policy_kwargs(pairs: Sequence[Sequence[int]]) -> dict[str, Any]:
    """What sbx's ``SACPolicy`` takes for the critic above (a ``partial``: saved and loaded with the model)."""
    return {"vector_critic_class": partial(RelativeVectorCritic, pairs=tuple((int(o), int(a)) for o, a in pairs))}



class AnchoredSquashedGaussianActor(SquashedGaussianActor):
    """sbx's squashed Gaussian actor with the pre-tanh mean of action ``a_k`` offset by ``atanh(clip(obs[o_k]))``
    for ``pairs`` ``((o, a), ...)`` (one pair per action value): an aim relative to what the observation locates."""

    pairs: Pairs = ()

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> Any:
        obs = Flatten()(x)
        h = obs
        for n_units in self.net_arch:
            h = self.activation_fn(nn.Dense(n_units)(h))
        mean = nn.Dense(self.action_dim)(h)
        log_std = jnp.clip(nn.Dense(self.action_dim)(h), self.log_std_min, self.log_std_max)
        if self.pairs:
            o = jnp.asarray([p[0] for p in self.pairs])
            a = jnp.asarray([p[1] for p in self.pairs])
            mean = mean.at[..., a].add(jnp.arctanh(jnp.clip(obs[..., o], -ANCHOR_CLIP, ANCHOR_CLIP)))
        return TanhTransformedDistribution(tfp.distributions.MultivariateNormalDiag(loc=mean,
                                                                                    scale_diag=jnp.exp(log_std)))


def actor_policy_kwargs(pairs: Sequence[Sequence[int]]) -> dict[str, Any]:
    """What sbx's ``SACPolicy`` takes for the anchored actor (a ``partial``: saved and loaded with the model)."""
    return {"actor_class": partial(AnchoredSquashedGaussianActor, pairs=tuple((int(o), int(a)) for o, a in pairs))}
