"""The actor in the goal's frame (``--goal-anchor``, :mod:`agent.goal_anchor`): at its start it prints where the
goal lacks height, on a real goal env's goals wherever they stand; a trained one keeps its offset when the goal
moves; it saves, loads and resumes with its anchor; the constant in the goal's frame prints at the lack's centroid;
and the CLI refuses the option where it does not fit in one line."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import cast

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from agent import goal_anchor as ga
from agent import goal_features as gf
from agent.cli.main import main
from agent.envs.goal_printing import PrintingGoalEnv
from agent.train import TrainConfig, train

ENV = "deepbuilder/PrintingGoalLocal-v0"
CONFIG = {"initial_blocks": (1, 1), "material": "rigid"}


@pytest.fixture(scope="module")
def canopy_env() -> Iterator[PrintingGoalEnv]:
    env = cast(PrintingGoalEnv, gym.make(ENV, briefs="canopy-small", config=CONFIG).unwrapped)
    env.reset(seed=5)
    yield env
    env.close()


def _policy(env: PrintingGoalEnv, anchor: bool) -> gf.GoalSACPolicy:
    th.manual_seed(0)
    return gf.GoalSACPolicy(env.observation_space, env.action_space, lambda _: 1e-3, goal_cells=env.goal_cells(),
                            goal_sigma=0.1, goal_anchor=anchor, net_arch=[32, 32])


def _obs(desired: np.ndarray, achieved: np.ndarray, n_obs: int) -> dict[str, th.Tensor]:
    return {"observation": th.zeros((1, n_obs)),
            "desired_goal": th.as_tensor(desired[None], dtype=th.float32),
            "achieved_goal": th.as_tensor(achieved[None], dtype=th.float32)}


def _mean_xy(policy: gf.GoalSACPolicy, obs: dict[str, th.Tensor]) -> np.ndarray:
    with th.no_grad():
        return policy.actor(obs, deterministic=True)[0, :2].numpy()  # type: ignore[arg-type]


def test_an_anchored_actor_prints_where_the_goal_lacks_wherever_it_stands(canopy_env: PrintingGoalEnv) -> None:
    env = canopy_env
    cells = np.asarray(env.goal_cells())
    n_obs = int(env.observation_space["observation"].shape[0])  # type: ignore[index]
    plain, anchored = _policy(env, False), _policy(env, True)
    assert isinstance(anchored.actor, gf.AnchoredActor) and not isinstance(plain.actor, gf.AnchoredActor)
    spacing = float(cells[1, 1] - cells[0, 1])
    desired, nothing = env._desired.copy(), np.zeros_like(env._desired)
    target = ga.lack_centroid({"desired_goal": desired, "achieved_goal": nothing}, cells)
    assert np.abs(target).max() < ga.ANCHOR_CLIP
    for shift in (0, 3, -3):  # the same canopy moved by 3 cells along x (x-major maps: 16 values a cell in x)
        moved = np.roll(desired, 16 * shift)
        c = ga.lack_centroid({"desired_goal": moved, "achieved_goal": nothing}, cells)
        assert abs(c[0] - target[0] - shift * float(cells[16, 0] - cells[0, 0])) < 1e-6
        # an untrained network's output is small: the anchored aim lands within about a cell of the centroid
        assert np.linalg.norm(_mean_xy(anchored, _obs(moved, nothing, n_obs)) - c) < 2 * spacing
    # what is built moves the anchor: half the rectangle met, the aim follows the rest
    half = desired.copy()
    xs = cells[:, 0]
    met = (desired > 0) & (xs < target[0])
    built = np.where(met, desired, 0.0)
    c_rest = ga.lack_centroid({"desired_goal": desired, "achieved_goal": built}, cells)
    assert c_rest[0] > target[0] + spacing / 2
    assert np.linalg.norm(_mean_xy(anchored, _obs(half, built, n_obs)) - c_rest) < 2 * spacing
    # the plain actor's aim does not follow the goal
    a0 = _mean_xy(plain, _obs(desired, nothing, n_obs))
    a3 = _mean_xy(plain, _obs(np.roll(desired, 48), nothing, n_obs))
    assert abs((a3 - a0)[0]) < spacing


def test_the_constant_in_the_goals_frame_and_its_inverse() -> None:
    cells = np.array([[-0.5, 0.0], [0.5, 0.0], [0.0, 0.5]])
    obs = {"desired_goal": np.array([0.2, 0.2, 0.0]), "achieved_goal": np.array([0.2, 0.0, 0.0])}
    c = ga.lack_centroid(obs, cells)
    assert np.allclose(c, [0.5, 0.0])  # only the second cell lacks
    a = ga.AnchoredConstantPolicy(np.array([0.0, 0.0, 0.3, 0, 0, 0, 0]), cells).act(obs)
    assert np.allclose(a[:2], [0.5, 0.0], atol=1e-6) and np.isclose(a[2], 0.3)
    right = ga.AnchoredConstantPolicy(np.array([0.4, 0.0, 0, 0, 0, 0, 0]), cells).act(obs)
    assert right[0] > 0.5 and np.isclose(right[0], np.tanh(np.arctanh(0.5) + np.arctanh(0.4)), atol=1e-5)
    met = {"desired_goal": obs["desired_goal"], "achieved_goal": obs["desired_goal"]}
    assert np.allclose(ga.lack_centroid(met, cells), 0.0)  # nothing lacks: the field's centre


def test_an_anchored_run_trains_saves_loads_and_resumes(tmp_path: Path) -> None:
    run = tmp_path / "ga"
    cfg = TrainConfig(algo="sac", env_id=ENV, run_dir=str(run), plays=2, her=True, goal_features=True,
                      goal_anchor=True, learning_starts=4, sac_actions_per_update=4, batch_size=8, net_arch=[32, 32],
                      checkpoint_every=2, progress_bar=False,
                      env_kwargs={"briefs": "column-low", "max_actions": 3, "goal_reward": "sparse", "config": CONFIG})
    assert train(cfg)["plays"] == 2
    from agent.evaluate import load_policy

    model = load_policy(run)
    assert isinstance(model.policy.actor, gf.AnchoredActor) and model.policy.goal_anchor
    obs = {key: np.zeros((1, 256), np.float32) for key in gf.KEYS}
    obs["observation"] = np.zeros((1, int(model.observation_space["observation"].shape[0])), np.float32)
    obs["desired_goal"][0, 40] = 0.5  # one cell: the aim goes with it
    a1 = model.predict(obs, deterministic=True)[0][0]
    obs["desired_goal"][0, 40], obs["desired_goal"][0, 200] = 0.0, 0.5
    a2 = model.predict(obs, deterministic=True)[0][0]
    cells = np.asarray(model.policy.goal_cells)
    # the two offsets from the cells' anchors are alike (the network sees other inputs, so not equal)
    d1 = np.arctanh(a1[:2]) - np.arctanh(np.clip(cells[40], -ga.ANCHOR_CLIP, ga.ANCHOR_CLIP))
    d2 = np.arctanh(a2[:2]) - np.arctanh(np.clip(cells[200], -ga.ANCHOR_CLIP, ga.ANCHOR_CLIP))
    assert np.linalg.norm(a2[:2] - a1[:2]) > 0.5 * np.linalg.norm(cells[200] - cells[40])
    assert np.linalg.norm(d1 - d2) < 0.5
    assert main(["train", "--resume", "--run-dir", str(run), "--plays", "3", "--no-progress"]) == 0
    assert isinstance(load_policy(run).policy.actor, gf.AnchoredActor)


@pytest.mark.parametrize("extra, expected", [
    (["--env", ENV], "deepbuilder train: expected --goal-anchor with --goal-features and --algo sac, got it with "
                     "--algo sac and no --goal-features"),
    (["--env", ENV, "--goal-features", "--algo", "td3"], "deepbuilder train: expected --goal-anchor with "
                                                         "--goal-features and --algo sac, got it with --algo td3"),
])
def test_the_anchor_where_it_does_not_fit_is_one_line(extra: list[str], expected: str, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--goal-anchor", "--plays", "1", "--run-dir", str(tmp_path / "x"), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == expected, err
    assert not (tmp_path / "x").exists()
