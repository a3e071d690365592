"""A tiny training run end to end through the ``deepbuilder`` CLI: pre-collect, train with logs and
checkpoints, resume, evaluate, plot. Real scene, real SB3; a few hundred actions."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from stable_baselines3.common.type_aliases import TrainFreq

from agent.cli import main
from agent.precollect import Transitions
from agent.train import TrainConfig, _schedule, build_model
from tests.agent.conftest import TOKEN


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_paper_defaults() -> None:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make("deepbuilder/BlockStackingLocal-v0")])
    try:
        sac = build_model(TrainConfig(algo="sac", plays=10), venv)
        td3 = build_model(TrainConfig(algo="td3", plays=10), venv)
    finally:
        venv.close()
    for m in (sac, td3):
        assert m.learning_rate == pytest.approx(3e-4)
        assert (m.gamma, m.batch_size, m.tau) == (0.99, 256, 0.005)
        assert m.policy_kwargs["net_arch"] == [256, 256]
        assert type(m.actor.optimizer).__name__ == "Adam"
    assert (cast(TrainFreq, sac.train_freq).frequency, sac.gradient_steps) == (200, 200)
    assert (cast(TrainFreq, td3.train_freq).frequency, td3.gradient_steps) == (800, 500)
    # two sessions: updates still every 200 / 800 actions, 1 / 0.625 gradient steps per action
    assert _schedule(TrainConfig(algo="sac", n_envs=2)) == (100, 200)
    assert _schedule(TrainConfig(algo="td3", n_envs=2)) == (400, 500)


def test_precollect_train_resume_eval_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    buf = tmp_path / "random.npz"
    assert main(["--log-level", "WARNING", "precollect", "--plays", "4", "--n-envs", "2", "--out", str(buf),
                 "--no-progress"]) == 0
    data = Transitions.load(buf)
    assert len(data) >= 80 and data.obs.shape[1] == 144 and data.actions.shape[1] == 6
    assert np.all(np.abs(data.actions) <= 1)
    assert len(rows(tmp_path / "random.plays.csv")) == 4

    run = tmp_path / "sac"
    common = ["--log-level", "WARNING", "train", "--run-dir", str(run), "--no-progress"]
    # small updates so that the smoke run trains: batch 32, updates as in the paper
    # 12 plays: SAC updates after 200 actions (play 10); SB3 logs every 4 plays (12)
    assert main([*common, "--algo", "sac", "--plays", "12", "--buffer", str(buf), "--checkpoint-every", "5",
                 "--batch-size", "32"]) == 0
    ckpt = run / "checkpoint"
    assert (ckpt / "model.zip").exists() and (ckpt / "replay_buffer.pkl").exists()
    assert json.loads((ckpt / "state.json").read_text())["plays"] == 12
    assert len(rows(run / "plays.csv")) == 12
    seg0 = run / "logs" / "segment_0"
    assert list(seg0.glob("events.out.tfevents.*")), "no TensorBoard file"
    progress = rows(seg0 / "progress.csv")
    assert progress and "train/actor_loss" in progress[-1] and "play/return" in progress[-1]

    assert main([*common, "--resume", "--plays", "15"]) == 0
    assert json.loads((ckpt / "state.json").read_text())["plays"] == 15
    played = rows(run / "plays.csv")
    assert [int(r["play"]) for r in played] == list(range(1, 16))
    assert int(played[-1]["timesteps"]) == 300  # the resumed run continues the action count
    assert (run / "logs" / "segment_1" / "progress.csv").exists()

    td3 = tmp_path / "td3"
    assert main(["--log-level", "WARNING", "train", "--run-dir", str(td3), "--no-progress", "--algo", "td3",
                 "--plays", "6", "--buffer", str(buf), "--batch-size", "32"]) == 0

    capsys.readouterr()
    out_json = tmp_path / "eval.json"
    assert main(["--log-level", "WARNING", "eval", str(run), "--episodes", "2", "--out", str(out_json)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 2 and summary["policy"] == "SAC" and summary["deterministic"] is True
    episodes = json.loads(out_json.read_text())["episodes"]
    assert len(episodes) == 2 and all("final_tower_blocks" in e for e in episodes)
    # deterministic policy, same seeds: the same towers again
    assert main(["--log-level", "WARNING", "eval", str(run), "--episodes", "2"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == summary

    png = tmp_path / "curves.png"
    assert main(["plot", f"SAC={run}", f"TD3={td3}", "--out", str(png), "--window", "3"]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_training_through_http_with_two_sessions_survives_a_killed_worker(tmp_path: Path, manager_url: str) -> None:
    """Two parallel sessions (a vector env of two instances) through the manager; the worker of one session
    is killed with SIGKILL in the middle of a play: that play is abandoned, the run goes on to its budget."""
    import os
    import signal

    import httpx
    from stable_baselines3.common.callbacks import BaseCallback

    from agent.train import train

    session = "http-train"
    killed: dict[str, Any] = {}

    class KillMidPlay(BaseCallback):
        """After the 7th action of the 2nd play (between two steps), SIGKILL session 0's worker."""

        def _on_step(self) -> bool:
            if self.num_timesteps == 2 * 27 and not killed:
                with httpx.Client(base_url=manager_url, timeout=10) as client:
                    inst = next(i for i in client.get("/instances").json()["instances"]
                                if i["session"] == f"{session}-0")
                killed.update(pid=inst["pid"], generation=inst["generation"])
                os.kill(inst["pid"], signal.SIGKILL)
            return True

    cfg = TrainConfig(
        algo="sac", run_dir=str(tmp_path / "http"), env_id="deepbuilder/BlockStacking-v0",
        env_kwargs={"manager_url": manager_url, "token": TOKEN}, n_envs=2, plays=6, session=session,
        batch_size=32, learning_starts=20, progress_bar=False, checkpoint_every=2,
    )
    result: dict[str, Any] = train(cfg, callbacks=[KillMidPlay()])
    assert "pid" in killed
    assert result["plays"] == 6
    played = rows(tmp_path / "http" / "plays.csv")
    assert len(played) == 6
    abandoned = [r for r in played if r["abandoned"] == "1"]
    assert len(abandoned) == 1 and int(abandoned[0]["drops"]) == 8
    assert all(int(r["drops"]) == 20 for r in played if r["abandoned"] == "0")
    # session 0 went on after the kill: plays finished after the abandoned one (its instance was deleted at close)
    assert int(played[-1]["play"]) > int(abandoned[0]["play"])


def test_cli_env_kwargs(monkeypatch: pytest.MonkeyPatch) -> None:
    from agent.cli import build_parser, env_kwargs

    monkeypatch.setenv("DEEPBUILDER_TOKEN", "from-env")
    args = build_parser().parse_args(["train", "--env", "deepbuilder/BlockStacking-v0", "--manager-url",
                                      "http://127.0.0.1:9", "--screenshots", "--config", '{"planner": "RRTConnect"}'])
    kw = env_kwargs(args)
    assert kw == {"config": {"planner": "RRTConnect", "screenshots": True}, "manager_url": "http://127.0.0.1:9",
                  "token": "from-env"}
    local = env_kwargs(build_parser().parse_args(["precollect", "--obs-noise", "0"]))
    assert local == {"config": {}, "obs_noise_std": 0.0}
    with pytest.raises(SystemExit):
        env_kwargs(build_parser().parse_args(["eval", "--random", "--config", "[1]"]))
