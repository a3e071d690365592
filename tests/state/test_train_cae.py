"""Training of the state CAE (simulation/state/train_cae.py) on a handful of 64^3 states (the architecture's grid):
logs, checkpoints, resume, the saved weights, and an overfitting check that the loss really falls."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch

from simulation.state.cae import load_weights
from simulation.state.data import Recipe, generate, manifest_sha256
from simulation.state.train_cae import (
    TrainConfig,
    make_optimizer,
    read_csv,
    reconstruction_metrics,
    train,
)

RECIPE = Recipe(max_segments=2)


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cae") / "data"
    generate(out, 4, 2, recipe=RECIPE, workers=1, shard_size=3, progress=False)
    return out


def _cfg(data: Path, run: Path, **kw: object) -> TrainConfig:
    base: dict[str, object] = {"batch_size": 2, "log_every": 1, "eval_every": 2, "checkpoint_every": 2,
                               "progress": False}
    return TrainConfig(data=str(data), run_dir=str(run), **{**base, **kw})  # type: ignore[arg-type]


def test_paper_optimiser_is_the_default() -> None:
    cfg = TrainConfig(data="d", run_dir="r")
    assert (cfg.optimizer, cfg.learning_rate, cfg.momentum, cfg.weight_decay, cfg.threads) == ("sgd", 0.02, 0.7,
                                                                                               0.0, 1)
    opt = make_optimizer(cfg, [torch.nn.Parameter(torch.zeros(2))])
    assert isinstance(opt, torch.optim.SGD)
    g = opt.param_groups[0]
    assert (g["lr"], g["momentum"], g["weight_decay"], g["nesterov"]) == (0.02, 0.7, 0.0, False)
    adam = make_optimizer(TrainConfig(data="d", run_dir="r", optimizer="adam"), [torch.nn.Parameter(torch.zeros(2))])
    assert isinstance(adam, torch.optim.Adam) and adam.param_groups[0]["lr"] == 1e-3
    with pytest.raises(ValueError, match="optimizer"):
        TrainConfig(data="d", run_dir="r", optimizer="rmsprop")


def test_metrics() -> None:
    t = np.full((8, 8, 8), 0.05)
    t[2:6, 2:6, 2:6] = -0.01
    m = reconstruction_metrics(t, t, 0.01)
    assert m["mse"] == 0.0 and m["iou"] == 1.0 and m["near_mae_mm"] == 0.0
    r = t + 0.002
    m = reconstruction_metrics(t, r, 0.01)
    assert m["mse"] == pytest.approx(4e-6) and m["near_mae_mm"] == pytest.approx(2.0) and m["iou"] == 1.0
    assert reconstruction_metrics(t, np.full_like(t, 0.05), 0.01)["iou"] == 0.0


def test_a_short_run_writes_logs_checkpoint_and_weights_and_resumes(data: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = train(_cfg(data, run, steps=3))
    assert out["step"] == 3 and out["samples"] == 6 and out["stopped"] == "steps"
    rows = read_csv(run / "train.csv")
    assert [r["step"] for r in rows] == [1, 2, 3] and all(np.isfinite(r["loss"]) for r in rows)
    assert [r["step"] for r in read_csv(run / "val.csv")] == [2, 3]
    assert list((run / "tb").glob("events.out.tfevents.*"))
    blob = torch.load(run / "checkpoint.pt", weights_only=True)
    assert blob["step"] == 3 and blob["config"]["optimizer"] == "sgd"
    model, meta = load_weights(run / "cae144.pt", latent=144, grid_bounds=[[-1.0, -0.25, -0.02], [-0.5, 0.25, 0.5]])
    assert not model.training
    assert meta.seed == 0 and manifest_sha256(data)[:16] in meta.data_recipe
    assert "procedural-printing-states" in meta.data_recipe and "3 steps of sgd" in meta.data_recipe
    assert {"val_mse", "val_near_mae_mm", "val_iou"} <= set(meta.metrics) and meta.metrics["steps"] == 3

    with pytest.raises(FileExistsError, match="resume"):
        train(_cfg(data, run, steps=5))
    more = train(_cfg(data, run, steps=5, optimizer="adam"), resume=True)  # the run keeps its optimiser
    assert more["step"] == 5 and more["samples"] == 10
    assert [r["step"] for r in read_csv(run / "train.csv")] == [1, 2, 3, 4, 5]
    assert torch.load(run / "checkpoint.pt", weights_only=True)["config"]["optimizer"] == "sgd"
    with pytest.raises(FileNotFoundError):
        train(_cfg(data, tmp_path / "none", steps=1), resume=True)


def test_a_resumed_run_repeats_an_uninterrupted_one(data: Path, tmp_path: Path) -> None:
    whole = train(_cfg(data, tmp_path / "whole", steps=4, eval_every=100))
    train(_cfg(data, tmp_path / "parts", steps=2, eval_every=100))
    with (tmp_path / "parts" / "train.csv").open("a", newline="") as fh:  # a row after the checkpoint: dropped
        csv.writer(fh).writerow([9, 0, 0, 1.0, 0.02, 0, 0])
    parts = train(_cfg(data, tmp_path / "parts", steps=4, eval_every=100), resume=True)
    a = [r["loss"] for r in read_csv(tmp_path / "whole" / "train.csv")]
    b = [r["loss"] for r in read_csv(tmp_path / "parts" / "train.csv")]
    assert len(a) == len(b) == 4
    np.testing.assert_allclose(a, b, rtol=1e-4)
    assert parts["metrics"]["val_mse"] == pytest.approx(whole["metrics"]["val_mse"], rel=1e-4)


def test_the_loss_falls_on_a_tiny_fixed_set(data: Path, tmp_path: Path) -> None:
    """Overfitting check: 20 steps of the paper's SGD on 2 states bring the loss to under a quarter."""
    out = train(_cfg(data, tmp_path / "fit", steps=20, train_limit=2, eval_every=1000, checkpoint_every=1000))
    losses = [r["loss"] for r in read_csv(tmp_path / "fit" / "train.csv")]
    assert len(losses) == 20
    assert np.mean(losses[-3:]) < 0.25 * losses[0], losses
    assert losses[-1] < losses[len(losses) // 2] < losses[0]
    assert out["samples"] == 40


def test_minutes_stop_a_run_early(data: Path, tmp_path: Path) -> None:
    out = train(_cfg(data, tmp_path / "brief", steps=1000, minutes=1e-6))
    assert out["stopped"] == "minutes" and out["step"] <= 1
    assert (tmp_path / "brief" / "cae144.pt").exists()
