"""Every registered id: the env checkers; for case A's ids a seeded replay over drops that stack, HTTP and
in-process agreement, bad input, and a worker killed mid-episode (case B's ids: tests/agent/test_printing_env.py)."""

from __future__ import annotations

import os
import signal
import time
from typing import Any, cast

import gymnasium as gym
import httpx
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from agent.envs import ENV_IDS, ENVS
from agent.envs.backends import HttpBackend, LocalBackend
from agent.envs.block_stacking import BlockStackingEnv
from tests.agent.conftest import TOKEN
from tests.support.poses import SOURCE_ACTION, action_at

#: case A's ids (the others are case B's, tested in test_printing_env.py; the goal ids: test_goal_stacking.py)
CASE_A_IDS = tuple(i for i in ENV_IDS if "BlockStacking" in i and "Goal" not in i)

#: fixed actions: random ones (most collide at P1)
ACTIONS = np.random.default_rng(7).uniform(-1, 1, size=(6, 6)).astype(np.float32)
#: drops that build: three blocks stacked at (-0.7, 0.1), one on the source, one off the field, one dropped from
#: 30 cm elsewhere on the field, a random collision, and a fourth on the stack
BUILD = np.array([
    action_at(-0.7, 0.1, 0.06), action_at(-0.7, 0.1, 0.14), action_at(-0.7, 0.1, 0.22), SOURCE_ACTION,
    action_at(-0.7, 0.72, 0.06), action_at(-0.95, -0.25, 0.3), ACTIONS[0].tolist(), action_at(-0.7, 0.1, 0.30),
], dtype=np.float32)
#: what BUILD does: the tallest stack after each action
BUILD_STACKS = [1, 2, 3, 3, 3, 3, 3, 4]


def assert_builds(rewards: list[float], infos: list[dict], observations: list[np.ndarray]) -> None:
    """BUILD really dropped, stacked and grew: not a run of collision penalties on an empty table."""
    assert [i["stack_blocks"] for i in infos] == BUILD_STACKS
    assert [i["grew"] for i in infos] == [True, True, True, False, False, False, False, True]
    assert infos[6]["collided"] and rewards[6] == pytest.approx(-0.25)
    assert all(r > 0.7 for k, r in enumerate(rewards) if infos[k]["grew"])
    assert all(r < 0.31 for k, r in enumerate(rewards) if not infos[k]["grew"])
    assert infos[-1]["tower_height"] == pytest.approx(0.32, abs=5e-3)
    assert infos[-1]["block_count"] == 7  # source and off-field blocks exist, but count for nothing
    assert observations[-1].max() * 1.6 == pytest.approx(0.32, abs=0.05)  # the height field sees the stack


def replay(env: gym.Env, seed: int, actions: np.ndarray) -> tuple[list[Any], list[Any], list[dict]]:
    obs, _ = env.reset(seed=seed)
    observations, rewards, infos = [obs], [], []
    for a in actions:
        obs, r, terminated, _truncated, info = env.step(a)
        assert not terminated
        observations.append(obs)
        rewards.append(r)
        infos.append(info)
    return observations, rewards, infos


def test_one_list_of_ids() -> None:
    assert ENV_IDS == ("deepbuilder/BlockStacking-v0", "deepbuilder/BlockStackingLocal-v0",
                       "deepbuilder/Printing-v0", "deepbuilder/PrintingLocal-v0",
                       "deepbuilder/PrintingGoal-v0", "deepbuilder/PrintingGoalLocal-v0",
                       "deepbuilder/BlockStackingGoal-v0", "deepbuilder/BlockStackingGoalLocal-v0")
    assert all(i in gym.registry for i in ENV_IDS)
    assert [e.needs_manager for e in ENVS] == [True, False, True, False, True, False, True, False]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_checkers(env_id: str, env_kwargs: Any) -> None:
    env = gym.make(env_id, **env_kwargs(env_id, f"check-{env_id.split('/')[1]}"))
    try:
        gym_check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", CASE_A_IDS)
def test_seeded_replay_is_reproducible(env_id: str, env_kwargs: Any) -> None:
    env = gym.make(env_id, **env_kwargs(env_id, f"replay-{env_id.split('/')[1]}"))
    try:
        obs_a, rew_a, info_a = replay(env, 123, BUILD)
        obs_b, rew_b, info_b = replay(env, 123, BUILD)
        obs_c, _, _ = replay(env, 124, BUILD[:1])
    finally:
        env.close()
    assert_builds(rew_a, info_a, obs_a)
    for a, b in zip(obs_a, obs_b, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rew_a == rew_b
    assert info_a == info_b
    assert not np.array_equal(obs_a[0], obs_c[0])  # another seed, another noise
    assert obs_a[0].shape == (144,) and obs_a[0].dtype == np.float32


def test_http_and_in_process_agree(env_kwargs: Any) -> None:
    """The same scene code behind HTTP and in-process: same rewards and (noise-free) observations."""
    results = []
    for env_id in CASE_A_IDS:
        env = gym.make(env_id, obs_noise_std=0.0, **env_kwargs(env_id, "agree"))
        try:
            results.append(replay(env, 5, BUILD))
        finally:
            env.close()
    (obs_h, rew_h, info_h), (obs_l, rew_l, info_l) = results
    assert_builds(rew_h, info_h, obs_h)
    np.testing.assert_allclose(rew_h, rew_l, atol=1e-9)
    assert [i["stack_blocks"] for i in info_h] == [i["stack_blocks"] for i in info_l]
    np.testing.assert_allclose([i["tower_tip"] for i in info_h], [i["tower_tip"] for i in info_l], atol=1e-9)
    for a, b in zip(obs_h, obs_l, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_tip_observation_follows_the_tallest_stack_on_the_field() -> None:
    """observe="heights+tip": the 4 values after the height field read the tallest stack's top as BUILD grows it (x, y
    over the field, height / 1.6, blocks / 20); the drops on the source and off the field leave them; the env
    checkers pass with 148 values."""
    env = cast(BlockStackingEnv, gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip",
                                          obs_noise_std=0.0, session="tip").unwrapped)
    try:
        gym_check_env(env, skip_render_check=True)
        observations, _, infos = replay(env, 5, BUILD)
    finally:
        env.close()
    assert [i["stack_blocks"] for i in infos] == BUILD_STACKS
    np.testing.assert_allclose(observations[0][-4:], [0.0, 0.0, 0.0, 0.0], atol=1e-6)  # the empty field's centre
    tips = np.array([o[-4:] for o in observations[1:]])
    np.testing.assert_allclose(tips[:, 0], 0.0, atol=0.03)  # the stack stands at x = -0.70: the field's centre
    np.testing.assert_allclose(tips[:, 1], 0.1 / 0.48, atol=0.03)
    np.testing.assert_allclose(tips[:, 2] * 1.6, [0.08 * n for n in BUILD_STACKS], atol=5e-3)
    np.testing.assert_allclose(tips[:, 3] * 20, BUILD_STACKS)
    np.testing.assert_allclose(tips[3], tips[2], atol=1e-3)  # a block on the source: not a stack (it settles by um)
    np.testing.assert_allclose(tips[4], tips[2], atol=1e-3)  # one off the field: neither
    np.testing.assert_array_equal(observations[-1][:144], observations[-1][:144].clip(-1, 2))
    with pytest.raises(ValueError, match="observe one of"):
        BlockStackingEnv(backend="local", observe="tip")


def test_structure_action_pointed_at_the_observed_tip_stacks() -> None:
    """With the structure action, an action whose x, y are the observed tip's and whose clearance is the least stacks
    block on block: what the tip observation offers a learner (a first drop off the centre starts the stack)."""
    env = cast(BlockStackingEnv, gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip",
                                          obs_noise_std=0.0, session="tip-point",
                                          config={"action_mode": "pose", "pose_height": "structure"}).unwrapped)
    try:
        obs, _ = env.reset(seed=3)
        obs, _, _, _, info = env.step(np.array([0.35, -0.3, -1.0, 0.0, 0.0, 0.0], dtype=np.float32))
        stacks = [info["stack_blocks"]]
        for _ in range(3):
            x, y = obs[-4:-2]
            obs, _, _, _, info = env.step(np.array([x, y, -1.0, 0.0, 0.0, 0.0], dtype=np.float32))
            stacks.append(info["stack_blocks"])
    finally:
        env.close()
    assert stacks == [1, 2, 3, 4]
    assert obs[-4:-2] == pytest.approx([0.35, -0.3], abs=0.05)
    assert obs[-1] * 20 == 4


def test_episode_is_twenty_drops_ended_by_truncation() -> None:
    env = gym.make("deepbuilder/BlockStackingLocal-v0")
    try:
        env.reset(seed=0)
        for i in range(20):
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            assert not terminated
            assert truncated == (i == 19)
        assert info["play"]["drops"] == 20
        assert set(info["reward_terms"]) >= {"total", "collision", "proximity", "control", "growth"}
    finally:
        env.close()


@pytest.mark.parametrize("env_id", CASE_A_IDS)
def test_bad_actions(env_id: str, env_kwargs: Any) -> None:
    env = cast(BlockStackingEnv, gym.make(env_id, **env_kwargs(env_id, f"bad-{env_id.split('/')[1]}")).unwrapped)
    try:
        env.reset(seed=1)
        with pytest.raises(ValueError, match="6 action values"):
            env.step(np.zeros(5, dtype=np.float32))
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([0, 0, np.nan, 0, 0, 0], dtype=np.float32))
        _, _, _, _, info = env.step(np.array([3.0, 0, 0, 0, 0, 0], dtype=np.float32))
        assert info["clipped"] is True
        _, _, _, _, info = env.step(np.zeros(6, dtype=np.float32))
        assert info["clipped"] is False
    finally:
        env.close()


def test_scene_refuses_bad_action_through_http_with_422(manager_url: str) -> None:
    """Below the env's own check: the scene answers a NaN action with 422, and the worker survives."""
    from agent.envs import scene_api

    client = httpx.Client(base_url=manager_url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60)
    inst = client.post("/instances", json={"session": "raw-422", "scene": scene_api.SCENE, "config": {}}).json()
    for action in ([0.0] * 5, [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0]):
        body = {"command": scene_api.STEP_COMMAND, "args": {scene_api.ACTION_ARG: action}}
        resp = client.post(f"/instances/{inst['id']}/call", content=_json_with_nan(body),
                           headers={"Content-Type": "application/json"})
        assert resp.status_code == 422, resp.text
    ok = client.post(f"/instances/{inst['id']}/call",
                     json={"command": scene_api.STEP_COMMAND, "args": {scene_api.ACTION_ARG: [0.0] * 6}})
    assert ok.status_code == 200
    assert ok.json()["generation"] == inst["generation"]
    client.delete(f"/instances/{inst['id']}")


def _json_with_nan(body: dict) -> bytes:
    import json

    return json.dumps(body, allow_nan=True).encode()


def test_worker_killed_mid_episode_truncates_and_next_reset_works(manager_url: str) -> None:
    env = cast(
        BlockStackingEnv,
        gym.make("deepbuilder/BlockStacking-v0", manager_url=manager_url, token=TOKEN, session="killed").unwrapped,
    )
    client = httpx.Client(base_url=manager_url, timeout=30)
    try:
        env.reset(seed=3)
        env.step(ACTIONS[0])
        backend = cast(HttpBackend, env.backend)
        inst_id = backend.instance_id
        before = client.get(f"/instances/{inst_id}").json()
        os.kill(before["pid"], signal.SIGKILL)
        # the watchdog restarts the worker with generation + 1; our episode's world is gone
        deadline = time.monotonic() + 20
        while client.get(f"/instances/{inst_id}").json()["generation"] == before["generation"]:
            assert time.monotonic() < deadline, "the manager did not restart the killed worker"
            time.sleep(0.05)
        _, reward, terminated, truncated, info = env.step(ACTIONS[1])
        assert truncated and not terminated
        assert info["instance_restarted"] is True
        assert reward == 0.0
        assert info["play"]["abandoned"] is True
        _obs, _ = env.reset(seed=3)
        assert backend.generation is not None and backend.generation > before["generation"]
        _, _, _, truncated, info = env.step(ACTIONS[0])
        assert not truncated and info["instance_restarted"] is False
    finally:
        env.close()
        client.close()


@pytest.mark.parametrize("env_id", CASE_A_IDS)
def test_screenshots_per_action_when_switched_on(env_id: str, env_kwargs: Any, tmp_path: Any) -> None:
    import zipfile

    from agent.envs import scene_api

    kwargs = env_kwargs(env_id, f"shots-{env_id.split('/')[1]}")
    env = cast(BlockStackingEnv, gym.make(env_id, config={scene_api.SCREENSHOT_CONFIG_KEY: True}, **kwargs).unwrapped)
    try:
        env.reset(seed=2)
        for a in ACTIONS[:2]:
            env.step(a)
        path = env.save_images(tmp_path / "shots.zip")
    finally:
        env.close()
    assert path is not None
    with zipfile.ZipFile(path) as zf:
        pngs = [n for n in zf.namelist() if n.endswith(".png")]
        assert len(pngs) >= 2
        assert zf.read(pngs[0])[:4] == b"\x89PNG"


def test_screenshots_are_off_by_default() -> None:
    env = cast(BlockStackingEnv, gym.make("deepbuilder/BlockStackingLocal-v0").unwrapped)
    try:
        env.reset(seed=2)
        env.step(ACTIONS[0])
        assert env.save_images(cast(LocalBackend, env.backend).session_dir / "none.zip") is None
    finally:
        env.close()


# ---------------------------------------------------------------- owned sessions (issue 9)
def _instance_state(manager_url: str, inst_id: str) -> str | None:
    resp = httpx.get(f"{manager_url}/instances/{inst_id}", timeout=30)
    return None if resp.status_code == 404 else str(resp.json()["state"])


def test_close_ends_the_instance_with_its_lease_alone(manager_url: str) -> None:
    """No admin token: the lease from POST /instances is enough to call and to end the session's instance."""
    env = cast(BlockStackingEnv, gym.make("deepbuilder/BlockStacking-v0", manager_url=manager_url,
                                          session="leased").unwrapped)
    env.reset(seed=0)
    env.step(BUILD[0])
    backend = cast(HttpBackend, env.backend)
    inst_id = backend.instance_id
    assert backend.lease and inst_id is not None
    # another client without the lease may neither act in this session nor take it over
    other = httpx.post(f"{manager_url}/instances/{inst_id}/call", json={"command": "act", "args": {"action": [0] * 6}})
    assert other.status_code == 403
    thief = cast(BlockStackingEnv, gym.make("deepbuilder/BlockStacking-v0", manager_url=manager_url,
                                            session="leased").unwrapped)
    with pytest.raises(ValueError, match="held"):
        thief.reset(seed=0)
    thief.close()
    assert _instance_state(manager_url, inst_id) == "RUNNING"
    env.close()
    assert _instance_state(manager_url, inst_id) in (None, "EXITED", "STOPPING")
    env.close()  # a second close does nothing


def test_an_env_never_closed_ends_its_instance_at_exit(manager_url: str, tmp_path: Any) -> None:
    import subprocess
    import sys

    script = (
        "import gymnasium as gym, agent.envs, numpy as np\n"
        f"env = gym.make('deepbuilder/BlockStacking-v0', manager_url={manager_url!r}, session='forgotten')\n"
        "env.reset(seed=0)\n"
        "print(env.unwrapped.backend.instance_id, flush=True)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=True)
    inst_id = out.stdout.strip().splitlines()[-1]
    assert _instance_state(manager_url, inst_id) in (None, "EXITED", "STOPPING")
