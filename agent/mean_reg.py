"""SAC (sbx) with the squashed Gaussian's pre-tanh mean penalised in the actor loss (``--mean-reg``).

Why: a SAC actor outputs ``tanh(u)``, ``u ~ N(mu(s), sigma(s))``. Where the critic's gradient points past the
action box's bound the mean ``mu`` grows without limit; ``tanh'(mu)`` then goes to zero and with it every gradient
that could bring the policy back. Case A's learners (issue 30) end there: the final models of the tall plan's five
seeds sat at the box's corner (+1, -1), 25-76 % of their action values beyond +-0.95, two of them dropping every
block just off the play field, where nothing stacks (``bench/action_saturation.py``); with ``coef`` 0.1 the same
seeds' final stacks rose from a median of 2.0 to 9.6 blocks (``bench/RESULTS.md``). Haarnoja et al.'s original SAC code
(``haarnoja/sac``, ``GaussianPolicy(reg=1e-3)``: the Gaussian's parameters regularised) had such a term; SB3 and
sbx dropped it. Here the actor loss is

    E[ alpha * log pi(a | s) - min_i Q_i(s, a) ] + coef * mean(mu(s)^2)

over the batch and the action values (``coef`` 0 is SB3's / sbx's SAC). Only the mean is penalised: the entropy
coefficient already governs sigma toward the target entropy.

With the anchored actor (``--actor-relative``, :class:`agent.critic_features.AnchoredSquashedGaussianActor`) and
``--mean-reg-offset`` the penalty is on the network's offset from the anchor, ``mu - atanh(clip(obs[o]))`` for the
anchored action values (``pairs``), rather than on ``mu`` itself: penalising the anchored mean pulls the aim from
the tip toward the field's centre (case A's seed 17 aimed 2.8 cm off the tip, issue 30), penalising the offset pulls
it toward the tip. The offset's anchor is clipped as the actor's is, so ``mu`` stays bounded either way.

This module imports jax; :func:`agent.learners.algo_class` imports it only when a coefficient is asked for.
"""

from __future__ import annotations

from functools import cache, partial
from typing import Any

import flax
import jax
import jax.numpy as jnp
from sbx import SAC

from agent.baselines import ANCHOR_CLIP

Pairs = tuple[tuple[int, int], ...]


def penalised_mean(mu: jax.Array, observations: jax.Array, pairs: Pairs) -> jax.Array:
    """What the penalty squares: ``mu`` (batch, n_act), less ``atanh(clip(obs[o]))`` at action ``a`` for each pair
    ``(o, a)`` (``observations`` (batch, ...) flattened as the actor flattens them)."""
    if not pairs:
        return mu
    obs = observations.reshape(observations.shape[0], -1)
    o = jnp.asarray([p[0] for p in pairs])
    a = jnp.asarray([p[1] for p in pairs])
    return mu.at[..., a].add(-jnp.arctanh(jnp.clip(obs[..., o], -ANCHOR_CLIP, ANCHOR_CLIP)))


@partial(jax.jit, static_argnames=["coef", "pairs"])
def _update_actor(actor_state: Any, qf_state: Any, ent_coef_state: Any, observations: jax.Array, key: jax.Array,
                  coef: float, pairs: Pairs) -> tuple[Any, Any, jax.Array, jax.Array, jax.Array]:
    """One actor step of SAC's loss plus ``coef * mean(m^2)``, ``m`` the :func:`penalised_mean`; returns what sbx's
    ``SAC.update_actor`` returns."""
    key, dropout_key, noise_key = jax.random.split(key, 3)

    def loss(params: flax.core.FrozenDict) -> tuple[jax.Array, jax.Array]:
        dist = actor_state.apply_fn(params, observations)
        actions = dist.sample(seed=noise_key)
        log_prob = dist.log_prob(actions).reshape(-1, 1)
        q = jnp.min(qf_state.apply_fn(qf_state.params, observations, actions, rngs={"dropout": dropout_key}),
                    axis=0)
        alpha = ent_coef_state.apply_fn({"params": ent_coef_state.params})
        mu = dist.distribution.mode()  # the pre-tanh mean (sbx's TanhTransformedDistribution)
        m = penalised_mean(mu, observations, pairs)
        return (alpha * log_prob - q).mean() + coef * jnp.mean(m ** 2), -log_prob.mean()

    (value, entropy), grads = jax.value_and_grad(loss, has_aux=True)(actor_state.params)
    return actor_state.apply_gradients(grads=grads), qf_state, value, key, entropy


@cache
def mean_regularised_sac(coef: float, pairs: Pairs = ()) -> type[SAC]:
    """sbx's SAC with the actor loss above (one class per coefficient and pairs: compile-time constants of the
    jitted update); ``pairs`` the anchored actor's ``((obs, act), ...)`` whose offset is penalised (``()``: the mean
    itself). ``coef`` must be > 0."""
    if not coef > 0:
        raise ValueError(f"expected a mean regularisation coefficient > 0, got {coef}")

    class MeanRegularisedSAC(SAC):
        @classmethod
        def update_actor_and_temperature(cls, actor_state: Any, qf_state: Any, ent_coef_state: Any,
                                         observations: jax.Array, target_entropy: Any, key: jax.Array) -> Any:
            actor_state, qf_state, actor_loss, key, entropy = _update_actor(
                actor_state, qf_state, ent_coef_state, observations, key, coef, pairs)
            ent_coef_state, ent_coef_loss = cls.update_temperature(target_entropy, ent_coef_state, entropy)
            return actor_state, qf_state, ent_coef_state, actor_loss, ent_coef_loss, key

    suffix = "_offset" if pairs else ""
    MeanRegularisedSAC.__name__ = MeanRegularisedSAC.__qualname__ = f"MeanRegularisedSAC_{coef:g}{suffix}"
    return MeanRegularisedSAC
