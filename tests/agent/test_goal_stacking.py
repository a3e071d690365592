"""The goal-conditioned block stacking env (issue 35) over HTTP and in-process: drops at the goal's x, y meet a
3-block goal and replay bit for bit, random actions do not, step rewards equal ``compute_reward`` of the goals (also
batched and after HER's relabelling), goals from the seed within the robot's reach or given, bad settings refused in
one line, and ``deepbuilder train --her`` on it end to end. The env checkers run over these ids with every other in
tests/agent/test_envs.py."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest

from agent.baselines import GoalStackOracle, oracle_for
from agent.cases import CASE_A
from agent.envs import ENV_IDS
from agent.envs.goal_stacking import BlockStackingGoalEnv, reach_blocks

GOAL_IDS = tuple(i for i in ENV_IDS if "BlockStackingGoal" in i)
LOCAL = "deepbuilder/BlockStackingGoalLocal-v0"


def drop_at_goal(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The scripted policy (agent.baselines.GoalStackOracle, the goal env's oracle): the structure action at the goal's
    x, y, the least clearance, no lean, no turn."""
    return GoalStackOracle().act(obs)


def play(env: BlockStackingGoalEnv, seed: int, policy: Any, options: dict | None = None
         ) -> tuple[list[dict], list[float], list[dict]]:
    obs, info = env.reset(seed=seed, options=options)
    observations, rewards, infos = [obs], [], [info]
    done = False
    while not done:
        obs, r, terminated, truncated, info = env.step(policy(obs))
        assert r == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)
        observations.append(obs)
        rewards.append(r)
        infos.append(info)
        done = terminated or truncated
    return observations, rewards, infos


def _comparable(info: dict) -> dict:
    """An info without the play's wall-clock seconds."""
    out = dict(info)
    if "play" in out:
        out["play"] = {k: v for k, v in out["play"].items() if k != "seconds"}
    return out


@pytest.mark.parametrize("env_id", GOAL_IDS)
def test_drops_at_the_goal_meet_it_and_replay_bit_equal(env_id: str, env_kwargs: Any) -> None:
    env = cast(BlockStackingGoalEnv, gym.make(env_id, goal_blocks=3,
                                              **env_kwargs(env_id, f"goal-{env_id[12:]}")).unwrapped)
    try:
        obs_a, rew_a, info_a = play(env, 3, drop_at_goal)
        obs_b, rew_b, info_b = play(env, 3, drop_at_goal)
        obs_c, _, info_c = play(env, 4, drop_at_goal)
    finally:
        env.close()
    assert rew_a == rew_b == [-1.0, -1.0, 0.0]  # sparse: met at the third block, terminated there
    assert [_comparable(i) for i in info_a] == [_comparable(i) for i in info_b]
    for a, b in zip(obs_a, obs_b, strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    goal, last = info_a[0]["goal"], info_a[-1]
    assert goal["blocks"] == 3 and goal["reachable"] is True
    assert last["is_success"] is True and last["stack_blocks"] == 3
    assert last["play"]["goal_success"] is True and last["play"]["return"] == -2.0 and last["play"]["drops"] == 3
    assert last["play"]["shaped_return"] > 2.0  # the paper's shaping, for comparison: three growths
    top = obs_a[-1]["achieved_goal"]
    assert np.hypot(*((top[:2] - obs_a[-1]["desired_goal"][:2]) * 0.48)) < 0.01  # the top stands at the goal
    assert top[2] * 20 == 3 and obs_a[0]["achieved_goal"].tolist() == [0.0, 0.0, 0.0]  # the empty field
    assert obs_a[0]["observation"].shape == (148,)  # heights and the tip, noised
    assert info_c[0]["goal"]["x"] != goal["x"]  # another seed, another goal
    assert not np.array_equal(obs_c[0]["desired_goal"], obs_a[0]["desired_goal"])


def test_the_goal_envs_oracle_drops_at_the_goal() -> None:
    env = gym.make(LOCAL, goal_blocks=3)
    try:
        oracle = oracle_for(CASE_A, env)
        assert isinstance(oracle, GoalStackOracle)
        obs, info = env.reset(seed=5)
        oracle.reset(obs, info)
        np.testing.assert_array_equal(oracle.act(obs)[:2], obs["desired_goal"][:2])
    finally:
        env.close()


def test_random_actions_mostly_miss_a_small_goal() -> None:
    env = cast(BlockStackingGoalEnv, gym.make(LOCAL, goal_blocks=3).unwrapped)
    rng = np.random.default_rng(0)
    try:
        met = [play(env, seed, lambda _o: rng.uniform(-1, 1, 6).astype(np.float32))[2][-1]["play"]["goal_success"]
               for seed in range(5)]
        scripted = [play(env, seed, drop_at_goal)[2][-1]["play"]["goal_success"] for seed in range(5)]
    finally:
        env.close()
    assert sum(met) <= 1 and all(scripted)


def test_compute_reward_batched_and_after_her_relabelling() -> None:
    rng = np.random.default_rng(1)
    for goal_reward in ("sparse", "dense"):
        env = cast(BlockStackingGoalEnv, gym.make(LOCAL, goal_blocks=4, goal_reward=goal_reward).unwrapped)
        try:
            obs, infos = play(env, 2, lambda o: rng.uniform(-1, 1, 6).astype(np.float32) if rng.random() < 0.5
                              else drop_at_goal(o))[::2]
        finally:
            env.close()
        achieved = np.stack([o["achieved_goal"] for o in obs[1:]])
        desired = np.stack([o["desired_goal"] for o in obs[1:]])
        # HER's "future" relabelling: each transition's goal is an achieved goal of a later step
        future = np.array([rng.integers(k, len(achieved)) for k in range(len(achieved))])
        relabelled = achieved[future]
        for want in (desired, relabelled):
            batch = env.compute_reward(achieved, want, infos[1:])
            assert batch.shape == (len(achieved),)
            assert batch.tolist() == [env.compute_reward(a, w, {}) for a, w in zip(achieved, want, strict=True)]
        assert env.compute_reward(achieved, achieved, {}).tolist() == [0.0] * len(achieved)
        assert env.compute_reward(achieved[None], desired[None], {}).shape == (1, len(achieved))
    # the dense distance: 0 within the tolerance, then the x, y distance over the half field and the missing blocks
    env = BlockStackingGoalEnv(backend="local", goal_reward="dense")
    try:
        goal = np.array([0.0, 0.0, 4 / 20], np.float32)
        tops = np.array([[0.1, 0.0, 4 / 20], [0.0, 0.5, 4 / 20], [0.0, 0.0, 2 / 20], [0.0, 0.0, 5 / 20]], np.float32)
        np.testing.assert_allclose(env.compute_reward(tops, np.stack([goal] * 4), None),
                                   [0.0, -(0.24 - 0.06) / 0.48, -0.5, 0.0], atol=1e-6)
    finally:
        env.close()


def test_goals_are_drawn_within_the_reach_or_given() -> None:
    env = cast(BlockStackingGoalEnv, gym.make(LOCAL, goal_blocks=(3, 11)).unwrapped)
    try:
        env.reset(seed=0)
        drawn = [env.draw_goal() for _ in range(300)]
        assert all(reach_blocks(x, y) >= n for x, y, n in drawn)
        assert {n for _, _, n in drawn} == set(range(3, 12))
        assert min(x for x, _, n in drawn if n == 11) >= -0.7 - 1e-9  # 11 blocks: only on the robot's half
        assert all(abs(x + 0.7) <= 0.36 + 1e-9 and abs(y) <= 0.36 + 1e-9 for x, y, _ in drawn)
        _, info = env.reset(seed=5, options={"goal": {"x": -0.7, "y": 0.0, "blocks": 11}})
        assert info["goal"] == {"x": -0.7, "y": 0.0, "blocks": 11, "reachable": True}
        _, rewards, infos = play(env, 5, drop_at_goal, {"goal": {"x": -0.7, "y": 0.0, "blocks": 11}})
        assert infos[-1]["play"]["goal_success"] and len(rewards) == 11  # the table's reach holds there
        _, info = env.reset(seed=5, options={"goal": {"x": -1.05, "y": 0.3, "blocks": 11}})
        assert info["goal"]["reachable"] is False  # stated, not refused: beyond the measured reach
    finally:
        env.close()
    fixed = BlockStackingGoalEnv(backend="local", goal_xy=(-0.6, 0.1), goal_blocks=5)
    try:
        _, info = fixed.reset(seed=1)
        assert (info["goal"]["x"], info["goal"]["y"], info["goal"]["blocks"]) == (-0.6, 0.1, 5)
    finally:
        fixed.close()
    assert reach_blocks(-0.7, 0.0) == 11 and reach_blocks(-1.15, 0.0) == 0 and reach_blocks(-0.7, 0.0, 0.16) == 5


def test_bad_settings_are_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match="goal_blocks 1 <= lo <= hi <= max_drops"):
        BlockStackingGoalEnv(backend="local", goal_blocks=(3, 21))
    with pytest.raises(ValueError, match="goal x, y on the play field"):
        BlockStackingGoalEnv(backend="local", goal_xy=(0.5, 0.0))
    with pytest.raises(ValueError, match="goal_reward dense or sparse"):
        BlockStackingGoalEnv(backend="local", goal_reward="shaped")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no success_stack with a goal env"):
        BlockStackingGoalEnv(backend="local", success_stack=3)
    env = BlockStackingGoalEnv(backend="local", goal_blocks=14)
    try:
        with pytest.raises(ValueError, match="where the robot stacks 14 blocks"):
            env.reset(seed=0)
        _, info = env.reset(seed=0, options={"goal": {"x": -0.5, "y": 0.1}})  # a stated point: no draw to fail
        assert info["goal"] == {"x": -0.5, "y": 0.1, "blocks": 14, "reachable": False}
        with pytest.raises(ValueError, match="goal options among"):
            env.reset(seed=0, options={"goal": {"z": 1.0}})
    finally:
        env.close()


def test_her_trains_on_it_and_resumes(tmp_path: Path) -> None:
    from agent.cli.main import main
    from agent.train import TrainConfig, train

    run = tmp_path / "her"
    cfg = TrainConfig(algo="sac", env_id=LOCAL, run_dir=str(run), plays=3, her=True, learning_starts=10,
                      sac_actions_per_update=8, batch_size=16, net_arch=[32, 32], checkpoint_every=2,
                      progress_bar=False, env_kwargs={"goal_blocks": 3, "max_drops": 6})
    out = train(cfg)
    assert out["plays"] == 3 and out["timesteps"] <= 18
    import base64
    import zipfile

    with zipfile.ZipFile(run / "checkpoint" / "model.zip") as zf:
        data = json.loads(zf.read("data"))
    assert data["_n_updates"] > 0
    assert b"HerReplayBuffer" in base64.b64decode(data["replay_buffer_class"][":serialized:"])
    resumed = TrainConfig.load(run / "run.json")
    resumed.plays = 4
    assert train(resumed, resume=True)["plays"] == 4
    assert len((run / "plays.csv").read_text().splitlines()) == 5
    # the command line: --her is a goal env's, case A's too
    assert main(["train", "--env", LOCAL, "--her", "--plays", "2", "--run-dir", str(tmp_path / "cli"),
                 "--learning-starts", "10", "--no-progress", "--goal-reward", "dense"]) == 0
    assert len((tmp_path / "cli" / "plays.csv").read_text().splitlines()) == 3
    assert json.loads((tmp_path / "cli" / "run.json").read_text())["env_kwargs"]["goal_reward"] == "dense"
