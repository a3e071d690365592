"""The success's spare drops (``RewardParams.spare_drops``): without it, stacking 10 blocks, dropping the spare blocks
elsewhere and finishing last out-earns finishing at once (the exploit, on the real scene); with it, finishing at once
earns more, by the hand-computed bonus; and a success that nothing pays for is refused."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from agent.baselines import StackOracle
from agent.rewards import RewardParams, reward_params, spare_drops_bonus

TALL = {"growth_per_level": 0.35, "collapse_refund": True}
GAMMA = 0.99


def _returns(reward: dict[str, Any], farm: int) -> tuple[float, list[dict[str, float]], int]:
    """The discounted return of a play: the oracle's 10 blocks, ``farm`` drops far from the stack, then the 11th."""
    env = gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip", obs_noise_std=0.0, success_stack=11,
                   straight_down=True, reward=reward, config={"action_mode": "pose", "pose_height": "structure"})
    oracle = StackOracle(3)
    try:
        obs, info = env.reset(seed=100000)
        oracle.reset(obs, info)
        rewards: list[float] = []
        for _ in range(10):
            obs, r, _, _, info = env.step(oracle.act(obs))
            rewards.append(float(r))
        assert info["stack_blocks"] == 10  # the comparison starts from a built stack
        for k in range(farm):
            obs, r, terminated, _, info = env.step(np.array([0.9, 0.9 - 0.2 * k, -1.0], dtype=np.float32))
            rewards.append(float(r))
            assert not terminated and info["stack_blocks"] == 10
        obs, r, terminated, _, info = env.step(oracle.act(obs))
        rewards.append(float(r))
        assert terminated and info["success"]
    finally:
        env.close()
    return float(sum(GAMMA**t * r for t, r in enumerate(rewards))), [info["reward_terms"]], len(rewards)


def test_the_spare_drops_exploit_and_its_fix() -> None:
    now, _, _ = _returns(TALL, 0)
    later, _, _ = _returns(TALL, 5)
    assert later > now  # the exploit: five blocks dropped off the stack, then the 11th, pay more
    now_fixed, (terms,), drops = _returns({**TALL, "spare_drops": True}, 0)
    later_fixed, (terms_later,), drops_later = _returns({**TALL, "spare_drops": True}, 5)
    assert now_fixed > later_fixed
    assert drops == 11 and terms["spare"] == pytest.approx(9 * 0.3)
    assert drops_later == 16 and terms_later["spare"] == pytest.approx(4 * 0.3)
    assert terms["total"] == pytest.approx(sum(v for k, v in terms.items() if k != "total"))
    assert now_fixed - now == pytest.approx(GAMMA**10 * 9 * 0.3)


def test_the_bonus_by_hand_and_its_refusals() -> None:
    p = reward_params({**TALL, "spare_drops": True})
    assert spare_drops_bonus(9, p) == pytest.approx(9 * (p.prox_max + p.ctrl_max))
    assert spare_drops_bonus(0, p) == 0.0
    assert spare_drops_bonus(9, RewardParams()) == 0.0  # off: the paper's
    with pytest.raises(ValueError, match="expected drops_left >= 0, got -1"):
        spare_drops_bonus(-1, p)
    with pytest.raises(ValueError, match="expected a success_stack with the reward's spare_drops"):
        gym.make("deepbuilder/BlockStackingLocal-v0", reward={"spare_drops": True})
