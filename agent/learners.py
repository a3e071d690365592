"""The learner backends: which off-policy algorithms each offers and the classes that implement them.

* ``sb3`` -- stable-baselines3 (PyTorch): SAC and TD3, the paper's algorithms. The default.
* ``sbx`` -- sbx-rl (JAX, jit-compiled updates; SB3's API, replay buffer, logger, callbacks and ``learn``
  loop): SAC and TD3 as drop-ins, and TQC and CrossQ, which the paper did not have.

Both backends save ``model.zip`` / ``replay_buffer.pkl`` through SB3's code, so a run folder looks the same;
``run.json`` records the backend so that evaluation and resume load the right class. JAX is imported only
when an sbx learner is asked for.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:  # the CLI builds its parser from this table without importing torch or jax
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

Backend = Literal["sb3", "sbx"]
BACKENDS: tuple[str, ...] = ("sb3", "sbx")
#: the algorithms each backend offers, in the order the CLI lists them
ALGOS_OF: dict[str, tuple[str, ...]] = {"sb3": ("sac", "td3"), "sbx": ("sac", "td3", "tqc", "crossq")}
ALL_ALGOS: tuple[str, ...] = ("sac", "td3", "tqc", "crossq")


def check(backend: str, algo: str) -> None:
    """Raise ``ValueError`` naming what was expected when ``backend`` does not offer ``algo``."""
    if backend not in ALGOS_OF:
        raise ValueError(f"expected backend one of {', '.join(BACKENDS)}, got {backend!r}")
    if algo not in ALGOS_OF[backend]:
        offered = [b for b, algos in ALGOS_OF.items() if algo in algos]
        hint = f" ({algo!r} is offered by backend {', '.join(offered)})" if offered else ""
        raise ValueError(
            f"expected algo one of {', '.join(ALGOS_OF[backend])} for backend {backend!r}, got {algo!r}{hint}"
        )


def check_mean_reg(backend: str, algo: str, coef: float) -> None:
    """Raise ``ValueError`` unless ``coef`` is 0, or > 0 with sbx's SAC (the only learner with the term)."""
    if not (math.isfinite(coef) and coef >= 0):
        raise ValueError(f"expected a mean regularisation coefficient >= 0 (e.g. 1e-3), got {coef}")
    if coef and (backend, algo) != ("sbx", "sac"):
        raise ValueError(f"expected backend sbx and algo sac with a mean regularisation (its actor loss term is "
                         f"built on sbx's SAC), got backend {backend!r} and algo {algo!r}")


def check_demo_bc(backend: str, algo: str, coef: float, buffer: str | None) -> None:
    """Raise ``ValueError`` unless the cloning coefficient ``coef`` is > 0 with SB3's SAC and ``buffer`` a goal env's
    planned episodes (``agent.demo_bc`` clones them)."""
    if not coef > 0 or (backend, algo) != ("sb3", "sac"):
        raise ValueError(f"expected --demo-bc > 0 with backend sb3 and algo sac, got {coef} with backend {backend!r} "
                         f"and algo {algo!r}")
    from agent.demos import is_episodes_file

    if not buffer or not is_episodes_file(buffer):
        raise ValueError(f"expected --demo-bc with --buffer of planned episodes (precollect --planner), got "
                         f"{buffer or 'no --buffer'}")


def check_goal_features(backend: str, algo: str, env_id: str) -> None:
    """Raise ``ValueError`` unless SB3's SAC or TD3 learns on a printing goal env (``agent.goal_features``: its goals
    are height maps)."""
    if backend != "sb3" or algo not in ("sac", "td3") or "PrintingGoal" not in str(env_id):
        raise ValueError(f"expected --backend sb3, --algo sac or td3 and a printing goal env (--env "
                         f"deepbuilder/PrintingGoalLocal-v0 or PrintingGoal-v0) for --goal-features, got "
                         f"--backend {backend} --algo {algo} --env {env_id}")


def check_critic_pairs(backend: str, algo: str, pairs: list[list[int]], obs_dim: int | None = None,
                       act_dim: int | None = None, what: str = "critic") -> None:
    """Raise ``ValueError`` unless ``pairs`` is empty, or sbx's SAC with indices inside the spaces given."""
    if not pairs:
        return
    if (backend, algo) != ("sbx", "sac"):
        raise ValueError(f"expected backend sbx and algo sac with a relative {what} (built on sbx's SAC {what}), "
                         f"got backend {backend!r} and algo {algo!r}")
    for o, a in pairs:
        if o < 0 or a < 0 or (obs_dim is not None and o >= obs_dim) or (act_dim is not None and a >= act_dim):
            raise ValueError(f"expected observation indices in [0, {obs_dim}) and action indices in [0, {act_dim}) "
                             f"for the relative {what}, got the pair {o}:{a}")


def check_actor_pairs(backend: str, algo: str, pairs: list[list[int]], obs_dim: int | None = None,
                      act_dim: int | None = None) -> None:
    """:func:`check_critic_pairs`, and at most one pair per action value (an actor's mean has one anchor)."""
    check_critic_pairs(backend, algo, pairs, obs_dim, act_dim, what="actor")
    acts = [a for _, a in pairs]
    if len(set(acts)) != len(acts):
        raise ValueError(f"expected one observation value per action value for the relative actor, got the pairs "
                         f"{', '.join(f'{o}:{a}' for o, a in pairs)}")


def check_critic_layer_norm(backend: str, algo: str) -> None:
    """Raise ``ValueError`` unless sbx's SAC (its critic takes ``layer_norm``) learns."""
    if (backend, algo) != ("sbx", "sac"):
        raise ValueError(f"expected backend sbx and algo sac with --critic-layer-norm (sbx's SAC critic's option), got "
                         f"backend {backend!r} and algo {algo!r}")


#: the learners whose policy takes ``n_critics`` (sbx's and SB3's SAC, TD3 and TQC)
N_CRITICS_ALGOS = ("sac", "td3", "tqc")
#: the most critics a run may ask for (each one a network of the critic's size, updated every gradient step)
MAX_CRITICS = 20


def check_n_critics(n: int, algo: str) -> None:
    """Raise ``ValueError`` unless ``n`` critics (2 to :data:`MAX_CRITICS`) fit ``algo`` (one whose target and
    actor take the least of its critics: :data:`N_CRITICS_ALGOS`)."""
    if algo not in N_CRITICS_ALGOS:
        raise ValueError(f"expected algo {' or '.join(N_CRITICS_ALGOS)} with --n-critics (their policies take "
                         f"n_critics), got {algo!r}")
    if not 2 <= n <= MAX_CRITICS:
        raise ValueError(f"expected --n-critics between 2 and {MAX_CRITICS}, got {n}")


def check_n_step(n: int, goal_env: bool) -> None:
    """Raise ``ValueError`` unless ``n`` >= 1 steps of targets fit the learner (every learner here is off-policy)
    and its observation is flat (SB3's ``NStepReplayBuffer`` has no Dict form, so no goal env, no HER)."""
    if n < 1:
        raise ValueError(f"expected --n-step N >= 1 (1: the one-step target), got {n}")
    if n > 1 and goal_env:
        raise ValueError(f"expected --n-step 1 with a goal env (SB3's n-step buffer takes no Dict observation, so "
                         f"neither HER), got --n-step {n}")


def check_mean_reg_offset(mean_reg: float, actor_pairs: list[list[int]]) -> None:
    """Raise ``ValueError`` unless the offset penalty has a coefficient and an anchored actor to take it from."""
    if not (mean_reg > 0 and actor_pairs):
        raise ValueError(f"expected --mean-reg-offset with --mean-reg > 0 and --actor-relative (the offset is the "
                         f"anchored actor's), got --mean-reg {mean_reg or 'none'} and "
                         f"{'an' if actor_pairs else 'no'} --actor-relative")


def algo_class(backend: str, algo: str, mean_reg: float = 0.0, offset_pairs: Sequence[Sequence[int]] = ()) -> Any:
    """The class of ``algo`` in ``backend``, an ``OffPolicyAlgorithm`` (its ``load`` reads a saved ``model.zip``).

    ``mean_reg`` > 0: sbx's SAC with the actor's pre-tanh mean penalised (:mod:`agent.mean_reg`), or with
    ``offset_pairs`` (the anchored actor's ``[obs, act]`` pairs) the mean's offset from its anchor; the other
    learners have no such term (``ValueError``). Typed ``Any``: the constructors differ (policy_delay,
    top_quantiles_to_drop_per_net, no tau for CrossQ)."""
    check(backend, algo)
    check_mean_reg(backend, algo, mean_reg)
    if mean_reg:
        from agent.mean_reg import mean_regularised_sac

        return mean_regularised_sac(float(mean_reg), tuple((int(o), int(a)) for o, a in offset_pairs))
    if backend == "sb3":
        from stable_baselines3 import SAC, TD3

        return {"sac": SAC, "td3": TD3}[algo]
    import sbx

    classes: dict[str, type[OffPolicyAlgorithm]] = {
        "sac": sbx.SAC,
        "td3": sbx.TD3,
        "tqc": sbx.TQC,
        "crossq": sbx.CrossQ,
    }
    return classes[algo]


def relu(backend: str) -> Any:
    """ReLU as the backend's policies take it: a torch module class (sb3) or a jax function (sbx)."""
    if backend == "sb3":
        import torch

        return torch.nn.ReLU
    import flax.linen as nn

    fn: Callable[..., Any] = nn.relu
    return fn
