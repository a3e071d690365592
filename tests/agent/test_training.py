"""A tiny training run end to end through the ``deepbuilder`` CLI: pre-collect, train with logs and
checkpoints, resume, evaluate, plot. Real scene, real SB3; a few hundred actions."""

from __future__ import annotations

import csv
import json
import shutil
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


def test_sac_entropy_coefficient_choices() -> None:
    """The paper's learned coefficient from 1.0 (SB3's "auto"), learned from another start, or fixed."""
    import gymnasium as gym
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make("deepbuilder/BlockStackingLocal-v0")])
    try:
        auto, start, fixed = (build_model(TrainConfig(algo="sac", plays=10, sac_ent_coef=c), venv)
                              for c in ("auto", "auto_0.1", "0.05"))
        for bad in ("-1", "lots"):
            with pytest.raises(ValueError, match="entropy coefficient"):
                build_model(TrainConfig(algo="sac", plays=10, sac_ent_coef=bad), venv)
    finally:
        venv.close()
    assert float(torch.exp(auto.log_ent_coef.detach())) == pytest.approx(1.0)
    assert float(torch.exp(start.log_ent_coef.detach())) == pytest.approx(0.1)
    assert fixed.log_ent_coef is None and float(fixed.ent_coef_tensor) == pytest.approx(0.05)


@pytest.mark.parametrize("backend", ["sb3", "sbx"])
def test_the_target_entropy_per_dimension(backend: str) -> None:
    """SB3's target is -1 nat per action dimension; sac_target_entropy_per_dim scales it (6 values in case A)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make("deepbuilder/BlockStackingLocal-v0")])
    try:
        paper = build_model(TrainConfig(algo="sac", backend=cast(Any, backend), plays=10), venv)
        narrow = build_model(TrainConfig(algo="sac", backend=cast(Any, backend), plays=10,
                                         sac_target_entropy_per_dim=-3.0), venv)
    finally:
        venv.close()
    assert float(paper.target_entropy) == pytest.approx(-6.0)
    assert float(narrow.target_entropy) == pytest.approx(-18.0)


def test_precollect_train_resume_eval_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    buf = tmp_path / "random.npz"
    assert main(["--log-level", "WARNING", "precollect", "--local", "--plays", "4", "--n-envs", "2", "--out", str(buf),
                 "--no-progress"]) == 0
    data = Transitions.load(buf)
    assert len(data) >= 80 and data.obs.shape[1] == 144 and data.actions.shape[1] == 6
    assert np.all(np.abs(data.actions) <= 1)
    assert len(rows(tmp_path / "random.plays.csv")) == 4

    run = tmp_path / "sac"
    common = ["--log-level", "WARNING", "train", "--local", "--run-dir", str(run), "--no-progress"]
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

    with pytest.raises(SystemExit, match="--resume continues it"):  # a new run over one with a checkpoint
        main([*common, "--algo", "sac", "--plays", "12", "--buffer", str(buf)])
    assert len(rows(run / "plays.csv")) == 15

    td3 = tmp_path / "td3"
    td3_cmd = ["--log-level", "WARNING", "train", "--local", "--run-dir", str(td3), "--no-progress", "--algo", "td3",
               "--plays", "6", "--buffer", str(buf), "--batch-size", "32"]
    assert main(td3_cmd) == 0
    shutil.rmtree(td3 / "checkpoint")  # as if stopped before its first checkpoint: it starts anew, its log too
    assert main(td3_cmd) == 0
    assert [int(r["play"]) for r in rows(td3 / "plays.csv")] == list(range(1, 7))

    capsys.readouterr()
    out_json = tmp_path / "eval.json"
    assert main(["--log-level", "WARNING", "eval", str(run), "--episodes", "2", "--out", str(out_json)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 2 and summary["policy"] == "SAC" and summary["deterministic"] is True
    episodes = json.loads(out_json.read_text())["episodes"]
    assert len(episodes) == 2 and all("final_stack_blocks" in e for e in episodes)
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
    from agent.cli import build_parser
    from agent.cli.common import env_kwargs

    monkeypatch.setenv("DEEPBUILDER_TOKEN", "from-env")
    args = build_parser().parse_args(["train", "--env", "deepbuilder/BlockStacking-v0", "--manager-url",
                                      "http://127.0.0.1:9", "--screenshots", "--config", '{"planner": "RRTConnect"}'])
    kw = env_kwargs(args)
    assert kw == {"config": {"planner": "RRTConnect", "screenshots": True}, "manager_url": "http://127.0.0.1:9",
                  "token": "from-env"}
    local = env_kwargs(build_parser().parse_args(["precollect", "--env", "deepbuilder/BlockStackingLocal-v0",
                                                  "--obs-noise", "0"]))
    assert local == {"config": {}, "obs_noise_std": 0.0}
    with pytest.raises(SystemExit):
        env_kwargs(build_parser().parse_args(["eval", "--random", "--config", "[1]"]))


# --- the sbx (JAX) learner backend (issue 14) -------------------------------------------------------------------
# Short episodes (max_drops 5) and updates every 20 actions keep these runs at a few dozen actions.

SBX_ENV = {"max_drops": 5}


def sbx_config(run_dir: Path, algo: str, plays: int, buffer: Path | None = None) -> TrainConfig:
    return TrainConfig(
        algo=cast(Any, algo), backend="sbx", run_dir=str(run_dir), env_kwargs=dict(SBX_ENV), drops_per_play=5,
        plays=plays, buffer=str(buffer) if buffer else None, batch_size=32, checkpoint_every=5, progress_bar=False,
        sac_actions_per_update=20, td3_actions_per_update=20, td3_gradient_steps_per_update=10, log_interval=1,
    )


@pytest.fixture(scope="module")
def small_buffer(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Transitions]:
    """Two random plays of five drops through the real in-process scene, saved like ``deepbuilder precollect``."""
    from agent.precollect import collect_random
    from agent.vec import make_vec_env

    venv = make_vec_env("deepbuilder/BlockStackingLocal-v0", 1, dict(SBX_ENV), session="sbx-pre", seed=3)
    try:
        data, _ = collect_random(venv, 2, seed=3, progress=False)
    finally:
        venv.close()
    path = data.save(tmp_path_factory.mktemp("sbx") / "random.npz")
    return path, data


def saved_buffer(run: Path, data: Transitions) -> int:
    """The size of the run's saved replay buffer, after checking that it starts with the pre-collected ``data``."""
    from stable_baselines3.common.save_util import load_from_pkl

    rb = load_from_pkl(run / "checkpoint" / "replay_buffer.pkl")
    n = len(data)
    assert np.array_equal(rb.observations[:n, 0], data.obs) and np.array_equal(rb.actions[:n, 0], data.actions)
    assert np.array_equal(rb.rewards[:n, 0], data.rewards)
    assert np.abs(rb.actions[n : rb.size()]).sum(axis=-1).min() > 0  # then the run's own actions
    return int(rb.size())


def test_sbx_paper_defaults_and_extra_algos() -> None:
    import flax.linen as nn
    import gymnasium as gym
    import optax
    import sbx
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = DummyVecEnv([lambda: gym.make("deepbuilder/BlockStackingLocal-v0")])
    try:
        models = {a: build_model(TrainConfig(algo=cast(Any, a), backend="sbx", plays=10), venv)
                  for a in ("sac", "td3", "tqc", "crossq")}
    finally:
        venv.close()
    for algo, cls in (("sac", sbx.SAC), ("td3", sbx.TD3), ("tqc", sbx.TQC), ("crossq", sbx.CrossQ)):
        m = models[algo]
        assert type(m) is cls
        assert m.learning_rate == pytest.approx(3e-4) and (m.gamma, m.batch_size) == (0.99, 256)
        assert m.policy.net_arch_pi == [256, 256] and m.policy.net_arch_qf == [256, 256]  # not CrossQ's 1024
        assert m.policy.activation_fn is nn.relu and m.policy.optimizer_class is optax.adam
        freq, grad = (800, 500) if algo == "td3" else (200, 200)
        assert (cast(TrainFreq, m.train_freq).frequency, m.gradient_steps) == (freq, grad)
    for algo in ("sac", "td3", "tqc"):
        assert models[algo].tau == 0.005
    td3 = models["td3"]
    assert (td3.policy_delay, td3.target_policy_noise, td3.target_noise_clip) == (2, 0.2, 0.5)
    assert td3.action_noise is not None and np.allclose(td3.action_noise._sigma, 0.1)
    assert models["sac"].ent_coef_init == "auto" and models["sac"].target_entropy == -6
    tqc = models["tqc"]
    assert (tqc.policy.n_quantiles, tqc.policy_kwargs["top_quantiles_to_drop_per_net"]) == (25, 2)
    assert models["crossq"].policy_delay == 3 and models["crossq"].policy.batch_norm


def test_cli_refuses_algorithms_a_backend_lacks(tmp_path: Path) -> None:
    from agent import learners

    for algo in ("crossq", "tqc"):
        with pytest.raises(SystemExit, match=f"expected algo one of sac, td3 for backend 'sb3', got '{algo}'"):
            main(["train", "--algo", algo, "--run-dir", str(tmp_path / algo), "--no-progress"])
        with pytest.raises(ValueError, match="offered by backend sbx"):
            learners.check("sb3", algo)
        assert not (tmp_path / algo).exists()  # refused before anything was written
    with pytest.raises(ValueError, match="expected backend one of sb3, sbx, got 'keras'"):
        learners.check("keras", "sac")
    # a resume may not switch the learner under a run
    run = tmp_path / "run"
    run.mkdir()
    TrainConfig(algo="sac", backend="sbx", run_dir=str(run)).save(run / "run.json")
    with pytest.raises(SystemExit, match=r"expected --backend sbx .* got --backend sb3"):
        main(["train", "--resume", "--backend", "sb3", "--run-dir", str(run), "--no-progress"])
    with pytest.raises(SystemExit, match=r"expected --algo sac .* got --algo td3"):
        main(["train", "--resume", "--algo", "td3", "--run-dir", str(run), "--no-progress"])


def test_sbx_sac_run_buffer_resume_eval(tmp_path: Path, small_buffer: tuple[Path, Transitions],
                                        capsys: pytest.CaptureFixture[str]) -> None:
    import sbx

    from agent.evaluate import load_policy
    from agent.train import train

    buf, data = small_buffer
    run = tmp_path / "sbx_sac"
    assert train(sbx_config(run, "sac", plays=12, buffer=buf)) == {"run_dir": str(run), "plays": 12, "timesteps": 60}
    assert json.loads((run / "run.json").read_text())["backend"] == "sbx"
    ckpt = run / "checkpoint"
    assert json.loads((ckpt / "state.json").read_text()) == {"plays": 12, "timesteps": 60}
    assert saved_buffer(run, data) == len(data) + 60  # the pre-collected transitions, then every action of the run
    assert [int(r["play"]) for r in rows(run / "plays.csv")] == list(range(1, 13))
    seg0 = run / "logs" / "segment_0"
    assert list(seg0.glob("events.out.tfevents.*")), "no TensorBoard file"
    progress = rows(seg0 / "progress.csv")
    losses = [float(r["train/critic_loss"]) for r in progress if r.get("train/critic_loss")]
    assert losses and all(np.isfinite(losses)), "sbx SAC logged no update"
    trained = load_policy(run)
    assert type(trained) is sbx.SAC and trained._n_updates > 0

    # resume through the CLI: the backend comes from run.json, the plays continue without repeats
    # (17 plays: an update at 80 actions)
    assert main(["--log-level", "WARNING", "train", "--resume", "--run-dir", str(run), "--plays", "17",
                 "--no-progress"]) == 0
    played = rows(run / "plays.csv")
    assert [int(r["play"]) for r in played] == list(range(1, 18))
    assert int(played[-1]["timesteps"]) == 85
    assert json.loads((ckpt / "state.json").read_text())["plays"] == 17
    assert saved_buffer(run, data) == len(data) + 85  # the resumed run went on filling the saved buffer
    assert (run / "logs" / "segment_1" / "progress.csv").exists()
    resumed = load_policy(ckpt / "model.zip")  # finds run.json two folders up
    assert type(resumed) is sbx.SAC and resumed._n_updates > trained._n_updates

    capsys.readouterr()
    assert main(["--log-level", "WARNING", "eval", str(run), "--episodes", "1"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and summary["policy"] == "SAC" and summary["deterministic"] is True
    assert main(["--log-level", "WARNING", "eval", str(run), "--episodes", "1"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == summary  # deterministic


def test_sbx_td3_run_buffer_eval(tmp_path: Path, small_buffer: tuple[Path, Transitions],
                                 capsys: pytest.CaptureFixture[str]) -> None:
    import sbx

    from agent.evaluate import load_policy
    from agent.train import train

    buf, data = small_buffer
    run = tmp_path / "sbx_td3"
    assert train(sbx_config(run, "td3", plays=6, buffer=buf))["plays"] == 6
    assert saved_buffer(run, data) == len(data) + 30
    assert len(rows(run / "plays.csv")) == 6
    assert {p.name for p in (run / "checkpoint").iterdir()} == {"model.zip", "replay_buffer.pkl", "state.json"}
    model = load_policy(run)
    assert type(model) is sbx.TD3 and model._n_updates == 10  # one update of 10 steps after 20 actions
    progress = rows(run / "logs" / "segment_0" / "progress.csv")
    assert any(r.get("train/actor_loss") for r in progress)
    capsys.readouterr()
    assert main(["--log-level", "WARNING", "eval", str(run), "--episodes", "1"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["episodes"] == 1 and summary["policy"] == "TD3"


def test_train_turns_grad_mode_back_on(tmp_path: Path, small_buffer: tuple[Path, Transitions]) -> None:
    """A Ctrl-C inside one of SB3's ``torch.no_grad()`` blocks can leave grad mode off in the process; the next
    ``train()`` there (a notebook's) must still learn: SB3's SAC, updates from the first actions."""
    import torch

    from agent.train import train

    cfg = TrainConfig(algo="sac", run_dir=str(tmp_path / "run"), env_kwargs=dict(SBX_ENV), drops_per_play=5, plays=2,
                      buffer=str(small_buffer[0]), batch_size=8, checkpoint_every=5, progress_bar=False,
                      sac_actions_per_update=5)
    torch.set_grad_enabled(False)
    try:
        assert train(cfg)["plays"] == 2
        assert torch.is_grad_enabled()
    finally:
        torch.set_grad_enabled(True)
