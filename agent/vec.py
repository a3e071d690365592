"""Vector envs of several training sessions: one instance (session) per sub-env.

With ``n_envs > 1`` each sub-env runs in its own process (``SubprocVecEnv``), so that the HTTP calls
to different instances -- or in-process scenes -- proceed in parallel on the two cores.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv


def env_factory(env_id: str, env_kwargs: dict[str, Any], session: str, seed: int | None) -> Callable[[], gym.Env]:
    def make() -> gym.Env:
        import multiprocessing
        import signal

        import agent.envs  # noqa: F401  (registers the ids in a fresh subprocess)

        if multiprocessing.parent_process() is not None:
            # Ctrl-C goes to the whole process group: the trainer handles it (final checkpoint), and a
            # sub-env process must live on until the trainer closes it
            signal.signal(signal.SIGINT, signal.SIG_IGN)

        kwargs = dict(env_kwargs)
        kwargs.setdefault("session", session)
        env = gym.make(env_id, **kwargs)
        env = Monitor(env)
        if seed is not None:
            env.action_space.seed(seed)
        return env

    return make


def make_vec_env(
    env_id: str,
    n_envs: int = 1,
    env_kwargs: dict[str, Any] | None = None,
    session: str = "agent",
    seed: int | None = None,
    subprocess: bool | None = None,
) -> VecEnv:
    """``n_envs`` sessions named ``{session}-{i}``; subprocesses when ``n_envs > 1`` unless told otherwise."""
    if n_envs < 1:
        raise ValueError(f"expected n_envs >= 1, got {n_envs}")
    fns = [
        env_factory(env_id, env_kwargs or {}, f"{session}-{i}", None if seed is None else seed + i)
        for i in range(n_envs)
    ]
    use_subproc = n_envs > 1 if subprocess is None else subprocess
    venv: VecEnv = SubprocVecEnv(fns, start_method="forkserver") if use_subproc else DummyVecEnv(fns)
    if seed is not None:
        venv.seed(seed)
    return venv
