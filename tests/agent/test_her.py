"""Hindsight Experience Replay on the goal env (issue 35): a handful of plays end to end with gradient updates, the
buffer a HerReplayBuffer saved with the checkpoint, and a resume that loads it and trains on; ``--her`` without a
goal env is one line, exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from stable_baselines3 import HerReplayBuffer

from agent.cli.main import main
from agent.train import TrainConfig, train

ENV = "deepbuilder/PrintingGoalLocal-v0"


def test_her_trains_checkpoints_and_resumes(tmp_path: Path) -> None:
    run = tmp_path / "her"
    cfg = TrainConfig(algo="sac", env_id=ENV, run_dir=str(run), plays=4, her=True, learning_starts=10,
                      sac_actions_per_update=8, batch_size=16, net_arch=[32, 32], checkpoint_every=2,
                      progress_bar=False, env_kwargs={"briefs": "column-low", "max_actions": 4,
                                                      "config": {"material": "rigid", "initial_blocks": [1, 1]}})
    out = train(cfg)
    assert out["plays"] == 4 and out["timesteps"] <= 16
    assert json.loads((run / "run.json").read_text())["her"] is True
    assert (run / "checkpoint" / "replay_buffer.pkl").stat().st_size > 0
    import zipfile

    with zipfile.ZipFile(run / "checkpoint" / "model.zip") as zf:  # SB3 would need the env to load a HER model
        data = json.loads(zf.read("data"))
    assert data["_n_updates"] > 0  # gradient steps on relabelled goals happened
    import base64

    assert b"HerReplayBuffer" in base64.b64decode(data["replay_buffer_class"][":serialized:"])
    from agent.evaluate import load_policy

    policy = load_policy(run)  # without the env, for eval, design and execute
    assert policy.predict({k: v[None] for k, v in _goal_obs().items()}, deterministic=True)[0].shape == (1, 7)
    resumed = TrainConfig.load(run / "run.json")
    resumed.plays = 6
    captured: dict[str, object] = {}

    from stable_baselines3.common.callbacks import BaseCallback

    class Peek(BaseCallback):
        def _on_step(self) -> bool:
            captured["buffer"] = self.model.replay_buffer
            return True

    again = train(resumed, resume=True, callbacks=[Peek()])
    assert again["plays"] == 6 and again["timesteps"] > out["timesteps"]
    buffer = captured["buffer"]
    assert isinstance(buffer, HerReplayBuffer) and buffer.size() >= out["timesteps"]  # the saved buffer came back
    assert len((run / "plays.csv").read_text().splitlines()) == 7


def _goal_obs() -> dict:
    import numpy as np

    return {"observation": np.zeros(256, np.float32), "achieved_goal": np.zeros(256, np.float32),
            "desired_goal": np.zeros(256, np.float32)}


def test_her_needs_a_goal_env(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--her", "--local", "--plays", "1", "--run-dir", str(tmp_path / "x")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("deepbuilder train: expected a goal env with --her") and "\n" not in err
    assert not (tmp_path / "x").exists()


def test_goal_reward_needs_a_goal_env(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--goal-reward", "sparse", "--local", "--plays", "1", "--run-dir", str(tmp_path / "x")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("deepbuilder train: expected a goal env with --goal-reward") and "\n" not in err
    assert not (tmp_path / "x").exists()
