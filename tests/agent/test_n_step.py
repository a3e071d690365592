"""The critic's n-step targets (``--n-step``, ``TrainConfig.n_step``): a real case A run keeps SB3's n-step buffer
with the run's gamma across a resume, its sampled targets are the discounted rewards of the next n drops of the same
play (checked by hand from the stored transitions), and the CLI's one-line errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.cli import main


def _buffer(run: Path) -> tuple[Any, dict[str, Any]]:
    from stable_baselines3.common.buffers import NStepReplayBuffer

    from agent import learners

    cfg = json.loads((run / "run.json").read_text())
    model = learners.algo_class("sbx", "sac").load(run / "checkpoint" / "model.zip", device="cpu")
    model.load_replay_buffer(run / "checkpoint" / "replay_buffer.pkl")
    rb = model.replay_buffer
    assert isinstance(rb, NStepReplayBuffer)
    return rb, cfg


def test_n_step_targets_are_the_plays_next_rewards_and_survive_a_resume(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "r"
    argv = ["train", "--local", "--backend", "sbx", "--action", "structure", "--observe", "heights+tip",
            "--play-length", "4", "--plays", "3", "--learning-starts", "4", "--batch-size", "8", "--no-progress",
            "--gamma", "0.8", "--n-step", "3", "--run-dir", str(run)]
    assert main(argv) == 0
    rb, cfg = _buffer(run)
    assert cfg["n_step"] == 3 and rb.n_steps == 3 and rb.gamma == pytest.approx(0.8)
    n = rb.pos
    rewards, dones = rb.rewards[:n, 0], rb.dones[:n, 0] + rb.timeouts[:n, 0]
    for i in range(n):
        want, disc = 0.0, 1.0
        for k in range(3):  # the play's next rewards, cut where it ends (or where the buffer does)
            if i + k >= n:
                break
            want += disc * float(rewards[i + k])
            disc *= 0.8
            if dones[i + k]:
                break
        got = rb._get_samples(np.array([i]))
        assert float(got.rewards[0, 0]) == pytest.approx(want, rel=1e-5, abs=1e-6), i
    assert main(["train", "--resume", "--run-dir", str(run), "--plays", "4", "--no-progress"]) == 0
    rb2, _ = _buffer(run)
    assert rb2.n_steps == 3 and rb2.gamma == pytest.approx(0.8) and rb2.pos > n
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["train", "--resume", "--run-dir", str(run), "--plays", "5", "--n-step", "5", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith("deepbuilder train: expected --n-step 3 (or none) to resume"), err


@pytest.mark.parametrize(("extra", "start"), [
    (["--n-step", "0"], "deepbuilder train: expected --n-step N >= 1"),
    (["--n-step", "3", "--env", "deepbuilder/PrintingGoalLocal-v0", "--her"],
     "deepbuilder train: expected --n-step 1 with a goal env"),
])
def test_n_step_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str],
                                    start: str) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--local", "--plays", "1", *extra, "--run-dir", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith(start) and "\n" not in err, err
    assert not (tmp_path / "x").exists()
