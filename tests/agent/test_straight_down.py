"""Case A's straight-down action (``straight_down=True``, ``--straight-down``): x, y and the clearance alone, the
lean and the yaw held at 0 -- the same scene replies as the six-value action with them at 0, Gymnasium's and SB3's
env checkers, the oracle in three values, and the CLI's one-line refusals."""

from __future__ import annotations

from typing import cast

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from agent.baselines import StackOracle, oracle_for, rows_of
from agent.cases import CASE_A
from agent.cli import build_parser
from agent.envs.block_stacking import BlockStackingEnv

STRUCTURE = {"action_mode": "pose", "pose_height": "structure"}
#: drops of the structure action: three on one spot at the least clearance, one elsewhere lower, one off the field
DROPS = np.array([[0.3, -0.2, -1.0], [0.3, -0.2, -1.0], [0.31, -0.21, -0.9], [-0.5, 0.4, -0.5], [1.0, 1.0, 0.0],
                  [0.3, -0.2, -1.0]], dtype=np.float32)


def _env(straight_down: bool, session: str) -> BlockStackingEnv:
    return cast(BlockStackingEnv, gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip",
                                           obs_noise_std=0.0, session=session, config=dict(STRUCTURE),
                                           straight_down=straight_down).unwrapped)


def test_three_values_play_as_six_with_no_lean_and_no_yaw() -> None:
    short, full = _env(True, "sd-short"), _env(False, "sd-full")
    try:
        assert short.action_space.shape == (3,) and full.action_space.shape == (6,)
        obs_s, _ = short.reset(seed=5)
        obs_f, _ = full.reset(seed=5)
        stacks = []
        for a in DROPS:
            obs_s, r_s, _, _, info_s = short.step(a)
            obs_f, r_f, _, _, info_f = full.step(np.concatenate([a, np.zeros(3, dtype=np.float32)]))
            assert r_s == r_f
            assert np.array_equal(obs_s, obs_f)
            assert info_s == info_f
            stacks.append(info_s["stack_blocks"])
    finally:
        short.close()
        full.close()
    assert stacks[:3] == [1, 2, 3]  # the drops built: the comparison is not of six collisions


def test_the_env_checkers_pass_and_bad_shapes_are_refused() -> None:
    env = _env(True, "sd-check")
    try:
        gym_check_env(env)
        sb3_check_env(env)
        env.reset(seed=0)
        with pytest.raises(ValueError, match="expected 3 action values, got shape \\(6,\\)"):
            env.step(np.zeros(6, dtype=np.float32))
    finally:
        env.close()
    with pytest.raises(ValueError, match=r"expected the pose action .* got action_mode 'joints'"):
        BlockStackingEnv(backend="local", straight_down=True)


def test_the_oracle_plays_three_values_and_builds_on_the_standing_stack() -> None:
    env = gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip", obs_noise_std=0.0, max_drops=4,
                   straight_down=True, config={**STRUCTURE, "initial_stacks": [2, 2], "initial_stack_blocks": [3, 3]})
    try:
        oracle = oracle_for(CASE_A, env)
        assert isinstance(oracle, StackOracle) and oracle.values == 3
        row = rows_of(env, oracle, [3], CASE_A)[0]
    finally:
        env.close()
    assert row["final_stack_blocks"] == 3 + 4
    with pytest.raises(ValueError, match="expected 3 or 6 action values, got 5"):
        StackOracle(5)


def test_the_cli_passes_it_for_case_a_with_a_pose_action_only() -> None:
    from agent.cli.common import env_kwargs

    parser = build_parser()
    kwargs = env_kwargs(parser.parse_args(["train", "--local", "--action", "structure", "--straight-down"]))
    assert kwargs["straight_down"] is True
    assert "straight_down" not in env_kwargs(parser.parse_args(["train", "--local", "--action", "structure"]))
    with pytest.raises(SystemExit, match="expected --straight-down with case a"):
        env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--action", "structure", "--straight-down"]))
    with pytest.raises(SystemExit, match="expected --straight-down with a pose action, got the joint action"):
        env_kwargs(parser.parse_args(["train", "--local", "--straight-down"]))
