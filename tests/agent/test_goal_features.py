"""The goal-map learner (``--goal-features``, :mod:`agent.goal_features`): the features read the lack of a real
goal env's goal where the action points (the env's cell centres in the goal maps' order), a critic given them
values a lacking cell above a print beside it where a plain critic fitted alike does not, a run with HER trains,
saves and loads with its critic, and the CLI refuses the option where it does not fit in one line."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import CombinedExtractor

from agent import goal_features as gf
from agent.cli.main import main
from agent.envs.goal_printing import PrintingGoalEnv
from agent.train import TrainConfig, train

ENV = "deepbuilder/PrintingGoalLocal-v0"
CONFIG = {"initial_blocks": (1, 1), "material": "rigid"}


@pytest.fixture(scope="module")
def column_env() -> Iterator[PrintingGoalEnv]:
    env = cast(PrintingGoalEnv, gym.make(ENV, briefs="column-low", config=CONFIG).unwrapped)
    env.reset(seed=3)
    yield env
    env.close()


def _field(env: PrintingGoalEnv, x: float, y: float) -> np.ndarray:
    (cx, cy), (sx, sy) = env.scene_cfg.field_center, env.scene_cfg.field_size
    return np.array([(x - cx) / (sx / 2), (y - cy) / (sy / 2)])


def _obs(desired: np.ndarray, achieved: np.ndarray) -> dict[str, th.Tensor]:
    return {"desired_goal": th.as_tensor(np.atleast_2d(desired), dtype=th.float32),
            "achieved_goal": th.as_tensor(np.atleast_2d(achieved), dtype=th.float32)}


def test_the_features_read_the_goals_lack_where_the_action_points(column_env: PrintingGoalEnv) -> None:
    env = column_env
    assert env.goal is not None and env.goal.kind == "column"
    x, y, _ = env.goal.params
    aim = _field(env, x, y)
    cells = th.as_tensor(env.goal_cells(), dtype=th.float32)
    desired = env._desired.copy()
    assert cells.shape == (desired.size, 2)
    nothing = np.zeros_like(desired)
    s = gf.summary(_obs(desired, nothing), cells)[0].numpy()
    spacing = float(cells[1, 1] - cells[0, 1])  # x-major: the next value is the next y
    assert np.linalg.norm(s[:2] - aim) < spacing  # the required cells' centroid is the column's foot
    assert s[2] > 0 and s[4] == 1.0
    acts = th.zeros((3, 7))
    acts[0, :2] = th.as_tensor(aim)
    acts[1, :2] = th.as_tensor(aim + np.array([0.0, 0.5]))
    acts[2, :2] = th.as_tensor(aim + np.array([0.0, 0.5]))
    obs = _obs(np.stack([desired] * 3), np.stack([nothing, nothing, desired]))
    look = gf.lookup(obs, acts, cells, sigma=spacing).numpy()
    assert look[0, 0] > 10 * max(look[1, 0], 1e-6)  # the lack under the column's foot, almost none beside it
    assert look[0, 2] < spacing and look[1, 2] > 0.4  # the nearest lacking cell
    assert np.isclose(look[1, 5], np.linalg.norm(look[1, 3:5])) and look[1, 5] > 0.4
    assert look[2, 0] == 0.0 and look[2, 2] < 1e-4  # met: nothing lacks anywhere
    assert gf.summary(_obs(desired, desired), cells)[0, 4] == 0.0


def test_the_lack_map_appends_the_lack_cell_by_cell_and_survives_the_policys_rebuild(
        column_env: PrintingGoalEnv) -> None:
    env = column_env
    space = cast(spaces.Dict, env.observation_space)
    cells = [list(c) for c in env.goal_cells()]
    desired = env._desired.copy()
    achieved = np.where(desired > 0, desired / 2, 0.3).astype(np.float32)  # half built; a ledge where none is asked
    obs = {**_obs(desired, achieved), "observation": th.zeros((1, int(np.prod(space["observation"].shape or (0,)))))}
    plain, with_map = gf.GoalFeaturesExtractor(space, cells), gf.GoalFeaturesExtractor(space, cells, lack_map=True)
    assert with_map.features_dim == plain.features_dim + len(cells)
    f = with_map(obs)[0].numpy()
    assert np.allclose(f[:plain.features_dim], plain(obs)[0].numpy())
    expected = np.where(desired > 0, desired / 2, 0.0)  # the lack: only on required cells, never the ledge
    assert np.allclose(f[plain.features_dim:], expected, atol=1e-6) and expected.max() > 0
    box = spaces.Box(-1.0, 1.0, (7,), np.float32)
    pol = gf.GoalSACPolicy(space, box, lambda _: 1e-4, goal_cells=cells, goal_sigma=2.0 / 16, goal_lack_map=True)
    again = gf.GoalSACPolicy(space, box, lambda _: 1e-4, **{
        k: v for k, v in pol._get_constructor_parameters().items() if k.startswith("goal_")})
    assert again.actor.features_extractor.features_dim == with_map.features_dim
    old = gf.GoalSACPolicy(space, box, lambda _: 1e-4, goal_cells=cells, goal_sigma=2.0 / 16)  # saved before the map
    assert old.actor.features_extractor.features_dim == plain.features_dim


def test_the_lack_map_without_the_goal_features_is_one_line(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--env", ENV, "--her", "--goal-lack-map", "--plays", "1", "--run-dir", str(tmp_path / "x")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "expected --goal-lack-map with --goal-features, got it alone" in err and "\n" not in err
    assert not (tmp_path / "x").exists()


def _critic(lookup: bool, space: spaces.Dict, cells: list[list[float]]) -> ContinuousCritic:
    box = spaces.Box(-1.0, 1.0, (7,), np.float32)
    if lookup:
        ext = gf.GoalFeaturesExtractor(space, cells)
        return gf.GoalLookupCritic(observation_space=space, action_space=box, net_arch=[64, 64],
                                   features_extractor=ext, features_dim=ext.features_dim, cells=cells,
                                   sigma=2.0 / 16, share_features_extractor=False)
    ext2 = CombinedExtractor(space)
    return ContinuousCritic(observation_space=space, action_space=box, net_arch=[64, 64], features_extractor=ext2,
                            features_dim=ext2.features_dim, share_features_extractor=False)


def _batch(rng: np.random.Generator, cells: np.ndarray, n: int) -> tuple[dict[str, th.Tensor], th.Tensor,
                                                                          np.ndarray]:
    """``n`` goals of one required cell each, nothing built, actions anywhere; reward 1 within 0.15 of it."""
    k = len(cells)
    target = rng.integers(k, size=n)
    desired = np.zeros((n, k), np.float32)
    desired[np.arange(n), target] = 0.5
    acts = rng.uniform(-1, 1, (n, 7)).astype(np.float32)
    near = rng.random(n) < 0.5  # half the actions near the target, as a learner's data would be
    acts[near, :2] = cells[target[near]] + rng.normal(0, 0.08, (int(near.sum()), 2))
    reward = (np.linalg.norm(acts[:, :2] - cells[target], axis=1) < 0.15).astype(np.float32)
    obs = {"observation": th.zeros((n, 4)), "achieved_goal": th.zeros((n, k)),
           "desired_goal": th.as_tensor(desired)}
    return obs, th.as_tensor(np.concatenate([acts, reward[:, None]], axis=1)), cells[target]


def test_a_critic_given_the_lookup_values_the_lacking_cell_where_a_plain_one_does_not(
        column_env: PrintingGoalEnv) -> None:
    cells_list = column_env.goal_cells()
    cells = np.asarray(cells_list, np.float32)
    k = len(cells)
    space = spaces.Dict({"observation": spaces.Box(-1, 1, (4,), np.float32),
                         "achieved_goal": spaces.Box(-1, np.inf, (k,), np.float32),
                         "desired_goal": spaces.Box(-1, np.inf, (k,), np.float32)})
    margins = {}
    for lookup in (True, False):
        th.manual_seed(0)
        rng = np.random.default_rng(0)
        critic = _critic(lookup, space, cells_list)
        opt = th.optim.Adam(critic.parameters(), lr=1e-3)
        for _ in range(300):  # fitted to immediate rewards, as a critic's first updates are
            obs, ar, _ = _batch(rng, cells, 128)
            q = critic(obs, ar[:, :7])
            loss = sum(((qi[:, 0] - ar[:, 7]) ** 2).mean() for qi in q)
            opt.zero_grad()
            loss.backward()
            opt.step()
        obs, _, where = _batch(np.random.default_rng(1), cells, 256)  # held-out goals
        on, off = th.zeros((256, 7)), th.zeros((256, 7))
        on[:, :2] = th.as_tensor(where)
        off[:, :2] = th.as_tensor(where + np.where(where[:, :1] < 0.5, [0.4, 0.0], [-0.4, 0.0]))  # 0.4 beside it
        with th.no_grad():
            o: Any = obs
            margins[lookup] = float((critic.q1_forward(o, on) - critic.q1_forward(o, off)).mean())
    assert margins[True] > 0.6, margins  # the reward is 1 on the cell, 0 off it
    assert margins[True] > margins[False] + 0.3, margins


def test_goal_features_train_with_her_save_and_load(tmp_path: Path) -> None:
    run = tmp_path / "gf"
    cfg = TrainConfig(algo="sac", env_id=ENV, run_dir=str(run), plays=3, her=True, goal_features=True,
                      learning_starts=8, sac_actions_per_update=8, batch_size=16, net_arch=[32, 32],
                      checkpoint_every=3, progress_bar=False,
                      env_kwargs={"briefs": "column-low", "max_actions": 4, "goal_reward": "sparse", "config": CONFIG})
    out = train(cfg)
    assert out["plays"] == 3
    from agent.evaluate import load_policy

    model = load_policy(run)
    assert isinstance(model.policy, gf.GoalSACPolicy)
    assert isinstance(model.policy.critic, gf.GoalLookupCritic)
    assert len(model.policy.goal_cells) == 256
    obs = {key: np.zeros((1, 256), np.float32) for key in gf.KEYS}
    obs["desired_goal"][0, 40] = 0.5
    a1 = model.predict(obs, deterministic=True)[0]
    obs["desired_goal"][0, 40], obs["desired_goal"][0, 200] = 0.0, 0.5
    a2 = model.predict(obs, deterministic=True)[0]
    assert a1.shape == (1, 7) and not np.allclose(a1, a2)  # the actor reads the goal
    # deepbuilder design builds with it; its retries after a failed print replay with the seed
    plans = []
    for name in ("d1", "d2"):
        code = main(["design", "column-low", "--model", str(run), "--resample-on-fail", "--seed", "3", "--out",
                     str(tmp_path / name), "--no-execute", "--config", json.dumps(CONFIG)])
        assert code in (0, 1)
        plans.append(json.loads((tmp_path / name / "plan.json").read_text()))
    assert plans[0]["actions"] and plans[0]["actions"] == plans[1]["actions"]
    assert plans[0]["model"] == str(run)
    # or with the mean moved after a failed print (both retries at once: refused)
    assert main(["design", "column-low", "--model", str(run), "--step-on-fail", "--seed", "3", "--out",
                 str(tmp_path / "d3"), "--no-execute", "--config", json.dumps(CONFIG)]) in (0, 1)
    assert json.loads((tmp_path / "d3" / "plan.json").read_text())["actions"]
    # each action chosen by the run's critic near its mean (agent.critic_select), stepped: the same plan twice
    chosen = []
    for name in ("d5", "d6"):
        assert main(["design", "column-low", "--model", str(run), "--step-on-fail", "--critic-select", "--seed", "3",
                     "--out", str(tmp_path / name), "--no-execute", "--config", json.dumps(CONFIG)]) in (0, 1)
        chosen.append(json.loads((tmp_path / name / "plan.json").read_text())["actions"])
    assert chosen[0] and chosen[0] == chosen[1]
    with pytest.raises(SystemExit) as exc:
        main(["design", "column-low", "--model", str(run), "--step-on-fail", "--resample-on-fail", "--out",
              str(tmp_path / "d4")])
    assert exc.value.code == 2 and not (tmp_path / "d4").exists()


@pytest.mark.parametrize("extra, expected", [
    (["--local"], "deepbuilder train: expected --backend sb3, --algo sac or td3 and a printing goal env"),
    (["--env", "deepbuilder/BlockStackingGoalLocal-v0"], "deepbuilder train: expected --backend sb3, --algo sac or "
                                                         "td3 and a printing goal env"),
    (["--env", ENV, "--backend", "sbx"], "deepbuilder train: expected --backend sb3, --algo sac or td3"),
])
def test_goal_features_where_they_do_not_fit_are_one_line(extra: list[str], expected: str, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--goal-features", "--plays", "1", "--run-dir", str(tmp_path / "x"), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(expected) and "\n" not in err, err
    assert not (tmp_path / "x").exists()
