"""Case B's env ids (``deepbuilder/Printing-v0`` over HTTP, ``deepbuilder/PrintingLocal-v0`` in-process): a seeded
replay of actions that really print (found by IK above the initial blocks of the reset), HTTP and in-process
agreement, bad input, the 30-action episode, and the scene's own 422 through the manager."""

from __future__ import annotations

import json
from typing import Any, cast

import gymnasium as gym
import httpx
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from agent.envs import ENV_IDS
from agent.envs.printing import PrintingEnv, observation_size
from simulation.worker.scenes.printing_spec import PrintingConfig
from tests.agent.conftest import TOKEN
from tests.support.print_poses import above_block, print_action

CASE_B_IDS = tuple(i for i in ENV_IDS if "Printing" in i and "Goal" not in i)  # the goal ids: test_goal_env.py
#: a quick, seeded configuration: one initial block, rigid, the CP-1 encoding (192 values)
CONFIG: dict[str, Any] = {"initial_blocks": (1, 1), "encoder": "cp1", "material": "ninjaflex"}
RANDOM = np.random.default_rng(3).uniform(-1, 1, size=(2, 7)).astype(np.float32)


def build_actions(blocks: list[dict[str, Any]]) -> np.ndarray:
    """On the block, on that segment, a random pair, and a cantilever off the top of the column (each segment
    printed 1 cm into the one below is 8 cm tall)."""
    cfg = PrintingConfig(**CONFIG)
    x, y, zc = blocks[0]["position"]
    first = above_block(cfg, blocks[0], overlap=0.01)
    second = print_action(cfg, x, y, zc + 0.045 + 0.08 + 0.045 - 0.01)
    side = print_action(cfg, x + 0.05, y, zc + 0.045 + 0.16 + 0.045 - 0.01)
    return np.array([first, second, *RANDOM, side], dtype=np.float32)


def replay(env: gym.Env, seed: int) -> tuple[list[np.ndarray], list[float], list[dict]]:
    obs, info = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], []
    for a in build_actions(info["blocks"]):
        obs, r, terminated, _, step_info = env.step(a)
        assert not terminated
        observations.append(obs)
        rewards.append(float(r))
        infos.append(step_info)
    return observations, rewards, infos


def assert_prints(rewards: list[float], infos: list[dict], observations: list[np.ndarray]) -> None:
    printed = [i["printable"] for i in infos]
    assert printed[0] and printed[1] and printed[4]
    assert [i["segment_count"] for i in infos][-1] == sum(printed)
    assert infos[1]["height_gain"] > 0.07
    assert all(r > 0.4 for r, p in zip(rewards, printed, strict=True) if p)  # proximity + printability at least
    assert all(0.0 <= r <= 1.0 for r in rewards)
    assert not np.allclose(observations[0], observations[2], atol=0.05)  # the observation sees the prints


@pytest.mark.parametrize("env_id", CASE_B_IDS)
def test_seeded_replay_prints_and_repeats(env_id: str, env_kwargs: Any) -> None:
    env = gym.make(env_id, config=CONFIG, **env_kwargs(env_id, f"replay-{env_id.split('/')[1]}"))
    try:
        obs_a, rew_a, info_a = replay(env, 21)
        obs_b, rew_b, info_b = replay(env, 21)
    finally:
        env.close()
    assert_prints(rew_a, info_a, obs_a)
    assert rew_a == rew_b and info_a == info_b
    for a, b in zip(obs_a, obs_b, strict=True):
        np.testing.assert_array_equal(a, b)
    assert obs_a[0].shape == (observation_size("cp1"),) == (192,) and obs_a[0].dtype == np.float32


def test_http_and_in_process_agree(env_kwargs: Any) -> None:
    results = []
    for env_id in CASE_B_IDS:
        env = gym.make(env_id, config=CONFIG, obs_noise_std=0.0, **env_kwargs(env_id, "agree-b"))
        try:
            results.append(replay(env, 8))
        finally:
            env.close()
    (obs_h, rew_h, info_h), (obs_l, rew_l, info_l) = results
    assert_prints(rew_h, info_h, obs_h)
    np.testing.assert_allclose(rew_h, rew_l, atol=1e-9)
    assert [i["segment_count"] for i in info_h] == [i["segment_count"] for i in info_l]
    for a, b in zip(obs_h, obs_l, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("env_id", CASE_B_IDS)
def test_bad_actions(env_id: str, env_kwargs: Any) -> None:
    env = cast(PrintingEnv, gym.make(env_id, config=CONFIG, **env_kwargs(env_id, f"bad-{env_id[12:]}")).unwrapped)
    try:
        env.reset(seed=1)
        with pytest.raises(ValueError, match="7 action values"):
            env.step(np.zeros(6, dtype=np.float32))
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([0, 0, np.nan, 0, 0, 0, 0], dtype=np.float32))
        _, _, _, _, info = env.step(np.array([3.0, 0, 0, 0, 0, 0, 0], dtype=np.float32))
        assert info["clipped"] is True
    finally:
        env.close()


def test_episode_is_thirty_actions_ended_by_truncation() -> None:
    env = gym.make("deepbuilder/PrintingLocal-v0", config=CONFIG)
    try:
        env.reset(seed=0)
        for i in range(30):
            _, r, terminated, truncated, info = env.step(env.action_space.sample())
            assert not terminated and truncated == (i == 29) and 0.0 <= r <= 1.0
        assert info["play"]["actions"] == 30 and "final_segments" in info["play"]
    finally:
        env.close()


def test_the_original_reward_preset() -> None:
    env = gym.make("deepbuilder/PrintingLocal-v0", config=CONFIG, reward="original")
    try:
        _, info = env.reset(seed=4)
        _, r, _, _, step = env.step(build_actions(info["blocks"])[0])
        assert step["printable"] and step["reward_terms"]["stage"] == pytest.approx(0.2) and r > 0.4
    finally:
        env.close()


def test_scene_refuses_bad_action_through_http_with_422(manager_url: str) -> None:
    client = httpx.Client(base_url=manager_url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60)
    inst = client.post("/instances", json={"session": "raw-422-b", "scene": "printing", "config": CONFIG}).json()
    try:
        for action in ([0.0] * 6, [0.0] * 8, [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0]):
            body = json.dumps({"command": "act", "args": {"action": action}}, allow_nan=True).encode()
            resp = client.post(f"/instances/{inst['id']}/call", content=body,
                               headers={"Content-Type": "application/json"})
            assert resp.status_code == 422, resp.text
        ok = client.post(f"/instances/{inst['id']}/call", json={"command": "act", "args": {"action": [0.0] * 7}})
        assert ok.status_code == 200 and ok.json()["generation"] == inst["generation"]
    finally:
        client.delete(f"/instances/{inst['id']}")
        client.close()


def test_the_heights_encoder_gives_a_256_value_observation() -> None:
    env = gym.make("deepbuilder/PrintingLocal-v0", config={**CONFIG, "encoder": "heights16"}, obs_noise_std=0.0)
    try:
        assert env.observation_space.shape == (observation_size("heights16"),) == (256,)
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=5)
        (fx, fy), (sx, sy) = PrintingConfig().field_center, PrintingConfig().field_size
        x, y, _ = info["blocks"][0]["position"]
        assert obs.reshape(16, 16)[int((x - fx + sx / 2) / sx * 16), int((y - fy + sy / 2) / sy * 16)] > 0.085
    finally:
        env.close()


def test_every_encoder_of_the_scene_has_its_observation_size_in_the_env() -> None:
    from simulation.state.encoders import ENCODERS

    sizes = {name: observation_size(name) for name in ENCODERS}  # raises for an encoder the env does not know
    assert sizes["cp4t"] == sizes["cp4"] == 768
    env = gym.make("deepbuilder/PrintingLocal-v0", config={**CONFIG, "encoder": "cp4t"}, obs_noise_std=0.0)
    try:
        obs, _ = env.reset(seed=5)
        assert obs.shape == env.observation_space.shape == (768,) and np.abs(obs).max() > 0
    finally:
        env.close()
