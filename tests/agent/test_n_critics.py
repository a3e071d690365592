"""More critics than the twin (``--n-critics``, ``TrainConfig.n_critics``): a real case A run (sbx SAC, the relative
critic, the straight-down action) has that many critics, keeps them across a resume, and its critic's value is the
least of them; SB3's SAC alike; the CLI's one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agent.cli import main

BASE = ["--local", "--action", "structure", "--straight-down", "--observe", "heights+tip", "--play-length", "3",
        "--learning-starts", "3", "--batch-size", "4", "--no-progress"]


def test_an_sbx_run_has_its_critics_and_keeps_them_on_resume(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    from agent import learners
    from agent.critic_select import critic_values

    run = tmp_path / "r"
    assert main(["train", *BASE, "--backend", "sbx", "--critic-relative", "tip", "--plays", "2", "--n-critics", "5",
                 "--run-dir", str(run)]) == 0
    assert json.loads((run / "run.json").read_text())["n_critics"] == 5
    model = learners.algo_class("sbx", "sac").load(run / "checkpoint" / "model.zip", device="cpu")
    pol = model.policy
    obs = np.zeros((1, 148), dtype=np.float32)
    acts = np.array([[0.0, 0.0, -1.0], [0.5, -0.5, 0.0]], dtype=np.float32)
    each = np.asarray(pol.qf.apply(pol.qf_state.params, np.repeat(obs, 2, 0), acts))
    assert each.shape == (5, 2, 1)
    assert not np.allclose(each[0], each[1])  # five networks, not one repeated
    assert critic_values(model, obs[0], acts) == pytest.approx(each.min(axis=0).reshape(-1))
    assert main(["train", "--resume", "--run-dir", str(run), "--plays", "3", "--no-progress"]) == 0
    resumed = learners.algo_class("sbx", "sac").load(run / "checkpoint" / "model.zip", device="cpu")
    assert resumed.policy.n_critics == 5
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["train", "--resume", "--run-dir", str(run), "--plays", "4", "--n-critics", "3", "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith("deepbuilder train: expected --n-critics 5 (or none) to resume"), err


def test_an_sb3_run_has_its_critics(tmp_path: Path) -> None:
    from agent import learners

    run = tmp_path / "r"
    assert main(["train", *BASE, "--plays", "1", "--n-critics", "3", "--run-dir", str(run)]) == 0
    model = learners.algo_class("sb3", "sac").load(run / "checkpoint" / "model.zip", device="cpu")
    assert len(model.critic.q_networks) == 3


@pytest.mark.parametrize(("cmd", "extra", "start"), [
    ("train", ["--n-critics", "1"], "deepbuilder train: expected --n-critics between 2 and 20, got 1"),
    ("train", ["--algo", "crossq", "--backend", "sbx", "--n-critics", "4"],
     "deepbuilder train: expected algo sac or td3 or tqc with --n-critics"),
    ("reproduce", ["--algos", "sac", "crossq", "--backend", "sbx", "--n-critics", "4"],
     "deepbuilder reproduce: expected algo sac or td3 or tqc with --n-critics (their policies take n_critics), got "
     "'crossq'"),
])
def test_n_critics_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], cmd: str,
                                       extra: list[str], start: str) -> None:
    out = ["--run-dir", str(tmp_path / "x")] if cmd == "train" else ["case-a", "--out", str(tmp_path / "x")]
    argv = [cmd, "--local", "--plays", "1", *extra, *out] if cmd == "train" else [cmd, out[0], "--local", "--plays",
                                                                                   "1", *extra, *out[1:]]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith(start) and "\n" not in err, err
    assert not (tmp_path / "x").exists()
