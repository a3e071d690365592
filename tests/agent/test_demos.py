"""The planner's plays as a goal learner's demonstrations (``agent.demos``, issue 35): recorded from the real
planner on the in-process goal env, saved and loaded the same, put into SB3's HerReplayBuffer as whole episodes
that HER relabels, and a training run that starts from them; the mistakes one line, exit 2."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback

import agent.envs  # noqa: F401  (the ids)
from agent.cli.main import main
from agent.demos import GOAL_KEYS, Episodes, collect_planner, fill_goal_buffer, is_episodes_file, record_play
from agent.envs.goal_printing import PrintingGoalEnv
from agent.errors import BadEpisodes
from agent.train import TrainConfig, train

ENV = "deepbuilder/PrintingGoalLocal-v0"
KWARGS: dict[str, Any] = {"briefs": "column-low", "max_actions": 4, "goal_reward": "sparse",
                          "config": {"material": "rigid", "initial_blocks": [1, 1]}}


def _env() -> PrintingGoalEnv:
    return cast(PrintingGoalEnv, gym.make(ENV, **KWARGS).unwrapped)


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Episodes, dict[str, Any]]:
    env = _env()
    try:
        data, figures = collect_planner(env, [200_000, 200_001], restarts=0, seed=0)
    finally:
        env.close()
    path = data.save(tmp_path_factory.mktemp("demos") / "demos", meta={"env": ENV})
    return path, data, figures


def test_planned_plays_are_kept_whole_and_come_back_the_same(planned: tuple[Path, Episodes, dict[str, Any]]) -> None:
    path, data, figures = planned
    assert path.suffix == ".npz" and is_episodes_file(path)
    assert figures["planned"] == 2 and figures["kept"] == data.plays == 2 and figures["transitions"] == len(data)
    ends = data.terminated | data.truncated
    for e in range(data.plays):  # each play ends once, on its last step, and its steps chain obs -> next obs
        idx = np.flatnonzero(data.episode == e)
        assert ends[idx].tolist() == [False] * (len(idx) - 1) + [True]
        for i, j in itertools.pairwise(idx):
            for key in GOAL_KEYS:
                assert np.array_equal(data.next_obs[key][i], data.obs[key][j])
    # the sparse reward: 0 where the goal vectors are met, else -1; a built column is met on its last step
    assert set(np.unique(data.rewards).tolist()) <= {-1.0, 0.0}
    assert figures["success"]["column-low"] == 1.0 and data.rewards[np.flatnonzero(ends)].tolist() == [0.0, 0.0]
    back = Episodes.load(path)
    for key in GOAL_KEYS:
        assert np.array_equal(back.obs[key], data.obs[key]) and np.array_equal(back.next_obs[key], data.next_obs[key])
    for name in ("actions", "rewards", "terminated", "truncated", "episode"):
        assert np.array_equal(getattr(back, name), getattr(data, name))
    assert not is_episodes_file(path.with_name("other.npz"))


def test_a_play_the_env_does_not_end_is_closed_as_truncated() -> None:
    env = _env()
    try:
        steps, _ = record_play(env, 200_000, [[0.9, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0]])  # one far print: not met
    finally:
        env.close()
    assert len(steps) == 1 and steps[0]["truncated"] and not steps[0]["terminated"]


def test_the_episodes_fill_a_her_buffer_that_relabels_them(planned: tuple[Path, Episodes, dict[str, Any]]) -> None:
    _, data, _ = planned
    env = gym.make(ENV, **KWARGS)
    try:
        from stable_baselines3.common.vec_env import DummyVecEnv

        venv = DummyVecEnv([lambda: env])
        rb = HerReplayBuffer(100, cast(gym.spaces.Dict, venv.observation_space), venv.action_space, env=venv,
                             n_sampled_goal=4)
        assert fill_goal_buffer(rb, data) == len(data) and rb.size() == len(data)
        lengths = rb.ep_length[:len(data), 0]  # every transition knows its play's length
        for e in range(data.plays):
            idx = np.flatnonzero(data.episode == e)
            assert (lengths[idx] == len(idx)).all()
        assert rb.timeouts[:len(data), 0].tolist() == data.truncated.tolist()
        batch = rb.sample(32, env=None)
        assert batch.rewards.shape == (32, 1) and set(np.unique(batch.rewards.numpy()).tolist()) <= {-1.0, 0.0}
        wrong = Episodes(obs={k: v[:, :3] for k, v in data.obs.items()}, next_obs=data.next_obs,
                         actions=data.actions, rewards=data.rewards, terminated=data.terminated,
                         truncated=data.truncated, episode=data.episode)
        with pytest.raises(BadEpisodes, match="planned on another env"):
            fill_goal_buffer(rb, wrong)
    finally:
        env.close()


def test_a_run_starts_from_the_episodes(tmp_path: Path, planned: tuple[Path, Episodes, dict[str, Any]]) -> None:
    path, data, _ = planned
    cfg = TrainConfig(algo="sac", env_id=ENV, run_dir=str(tmp_path / "run"), plays=2, her=True, buffer=str(path),
                      sac_actions_per_update=4, batch_size=8, net_arch=[16, 16], checkpoint_every=2,
                      progress_bar=False, env_kwargs=KWARGS)
    seen: dict[str, int] = {}

    class Peek(BaseCallback):
        def _on_step(self) -> bool:
            rb = cast(Any, self.model).replay_buffer
            seen.setdefault("first", rb.size())  # before the first own step is stored
            seen["last"] = rb.size()
            return True

    out = train(cfg, callbacks=[Peek()])
    assert out["plays"] == 2
    assert seen["first"] == len(data)  # the planned plays were in the buffer before the run's first step
    assert seen["last"] == len(data) + out["timesteps"] - 1  # and stay beside the run's own


@pytest.mark.parametrize(("args", "needle"), [
    (["precollect", "--planner", "--local", "--plays", "2"], "expected a printing goal env with --planner"),
    (["precollect", "--planner", "--env", ENV, "--plays", "5", "--seed", "99998"], "off the held-out seeds"),
    (["precollect", "--briefs", "column-low", "--env", ENV, "--plays", "1"], "with --planner"),
    (["train", "--env", ENV, "--buffer", "{demos}", "--n-envs", "2"], "expected --n-envs 1 with --buffer"),
    (["train", "--local", "--buffer", "{demos}"], "expected a goal env"),
    (["train", "--local", "--buffer", "missing.npz"], "(no such file)"),
])
def test_mistakes_are_one_line(args: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
                               planned: tuple[Path, Episodes, dict[str, Any]]) -> None:
    args = [a.replace("{demos}", str(planned[0])) for a in args]
    with pytest.raises(SystemExit) as exc:
        main([*args, "--out" if args[0] == "precollect" else "--run-dir", str(tmp_path / "out")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"deepbuilder {args[0]}: expected") and needle in err and "\n" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "out.npz").exists()


def test_the_clone_term_follows_the_q_filter(tmp_path: Path, planned: tuple[Path, Episodes, dict[str, Any]]) -> None:
    """Cloned where the critic rates the demonstrated action above the actor's own, not where it does not; the
    demonstrations are not saved with the model, and a resumed run takes them from its buffer again."""
    import torch as th

    from agent.demo_bc import DemoBCSAC

    path, data, _ = planned
    run = tmp_path / "bc"
    cfg = TrainConfig(algo="sac", env_id=ENV, run_dir=str(run), plays=2, her=True, buffer=str(path), demo_bc=5.0,
                      sac_actions_per_update=4, batch_size=8, net_arch=[16, 16], checkpoint_every=2,
                      progress_bar=False, env_kwargs=KWARGS)
    captured: dict[str, Any] = {}

    class Peek(BaseCallback):
        def _on_step(self) -> bool:
            captured["model"] = self.model
            return True

    train(cfg, callbacks=[Peek()])
    model = captured["model"]
    assert isinstance(model, DemoBCSAC) and model._demo_actions is not None
    assert len(model._demo_actions) == len(data)
    demo_a = model._demo_actions

    def critic_preferring(demo: bool) -> Any:
        def q(obs: Any, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
            gap = ((actions[:, None, :] - demo_a[None]) ** 2).sum(-1).min(dim=1).values[:, None]
            value = -gap if demo else gap  # highest at a demonstrated action, or lowest there
            return value, value
        return q

    model.demo_batch = len(data)
    real = model.critic
    try:
        model.critic = critic_preferring(True)
        loss, kept = model._clone_loss()
        assert kept == 1.0 and float(loss.detach()) > 0
        model.critic = critic_preferring(False)
        loss, kept = model._clone_loss()
        assert kept == 0.0 and float(loss.detach()) == 0.0
    finally:
        model.critic = real
    import zipfile

    with zipfile.ZipFile(run / "checkpoint" / "model.zip") as zf:
        assert "_demo_obs" not in zf.read("data").decode()
    resumed = TrainConfig.load(run / "run.json")
    assert resumed.demo_bc == 5.0
    resumed.plays = 3
    train(resumed, resume=True, callbacks=[Peek()])
    assert captured["model"]._demo_actions is not None and len(captured["model"]._demo_actions) == len(data)


def test_cloning_pulls_the_mean_action_to_the_demonstration(planned: tuple[Path, Episodes, dict[str, Any]]) -> None:
    import torch as th

    from agent.demo_bc import DemoBCSAC

    _, data, _ = planned
    env = gym.make(ENV, **KWARGS)
    try:
        model = DemoBCSAC("MultiInputPolicy", env, demo_bc=1.0, demo_batch=len(data), learning_rate=3e-3,
                          policy_kwargs={"net_arch": [32, 32]}, seed=0)
        model.set_demos(data)
        demo_a = cast(th.Tensor, model._demo_actions)
        model.critic = lambda obs, a: (-((a - demo_a) ** 2).sum(1, keepdim=True),) * 2  # type: ignore[assignment]
        obs = cast(dict[str, th.Tensor], model._demo_obs)
        with th.no_grad():
            before = float(((model.actor(obs, deterministic=True) - demo_a) ** 2).sum(1).mean())
        for _ in range(200):
            loss, _ = model._clone_loss()
            model.actor.optimizer.zero_grad()
            loss.backward()
            model.actor.optimizer.step()
        with th.no_grad():
            after = float(((model.actor(obs, deterministic=True) - demo_a) ** 2).sum(1).mean())
        assert after < 0.1 * before
    finally:
        env.close()


def test_demo_bc_needs_planned_episodes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--env", ENV, "--demo-bc", "1.0", "--plays", "1", "--run-dir", str(tmp_path / "x")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "expected --demo-bc with --buffer of planned episodes" in err and "\n" not in err
