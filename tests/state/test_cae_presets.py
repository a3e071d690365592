"""The CAE presets beside the paper's (issue 34): the strided encoder, the truncated SDF, the surface-weighted loss,
the grid's turns and mirrors, and a CPU-time budget."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from simulation.state.cae import CAE, StridedCAE, WeightsError, load_weights, make_model, save_weights, set_latent_stats
from simulation.state.data import CAEDataset, Recipe, generate
from simulation.state.encoders import make_encoder
from simulation.state.train_cae import TrainConfig, augment_batch, latent_stats, read_csv, train

BOUNDS = [[-1.0, -0.25, -0.02], [-0.5, 0.25, 0.5]]


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cae34") / "data"
    generate(out, 4, 2, recipe=Recipe(max_segments=2), workers=1, shard_size=3, progress=False)
    return out


def _cfg(data: Path, run: Path, **kw: object) -> TrainConfig:
    base: dict[str, object] = {"batch_size": 2, "log_every": 1, "eval_every": 2, "checkpoint_every": 2,
                               "progress": False, "optimizer": "adam", "arch": "strided", "truncation_voxels": 3.0,
                               "surface_weight": 4.0, "augment": True}
    return TrainConfig(data=str(data), run_dir=str(run), **{**base, **kw})  # type: ignore[arg-type]


def test_the_strided_model_keeps_144_values_and_a_truncated_one_stays_in_its_band() -> None:
    torch.manual_seed(0)
    m = make_model("strided", 144, truncation=0.024).eval()
    assert isinstance(m, StridedCAE) and isinstance(make_model("paper"), CAE)
    x = torch.randn(2, 1, 64, 64, 64)
    with torch.inference_mode():
        z = m.encode(x)
        r = m.decode(10.0 * z)  # far from anything trained: still within the truncation
    assert z.shape == (2, 144) and r.shape == (2, 1, 64, 64, 64)
    assert float(r.abs().max()) <= 0.024
    assert torch.equal(m.encode(x.clamp(-0.024, 0.024)), m.encode(x))  # the input is clamped as the target is
    with pytest.raises(ValueError, match="architecture"):
        make_model("dense")


def test_weights_carry_the_architecture_and_the_truncation(tmp_path: Path) -> None:
    m = make_model("strided", 144, truncation=0.024)
    save_weights(m, tmp_path / "w.pt", grid_bounds=BOUNDS, data_recipe="test", seed=1)
    back, meta = load_weights(tmp_path / "w.pt", latent=144, grid_bounds=BOUNDS)
    assert isinstance(back, StridedCAE) and back.truncation == pytest.approx(0.024)
    assert meta.arch == "strided" and list(meta.channels) == [16, 32, 32, 16]
    enc = make_encoder("cae144", (64, 64, 64), tmp_path / "w.pt", grid_bounds=np.asarray(BOUNDS))
    sdf = np.random.default_rng(0).normal(0, 0.1, (64, 64, 64)).astype(np.float32)
    np.testing.assert_allclose(enc.encode(sdf), back.encode_grid(sdf), rtol=1e-5, atol=1e-6)
    paper = make_model("paper")
    save_weights(paper, tmp_path / "p.pt", grid_bounds=BOUNDS, data_recipe="test", seed=1)
    p_back, p_meta = load_weights(tmp_path / "p.pt", latent=144)
    assert isinstance(p_back, CAE) and p_meta.arch == "paper" and p_meta.truncation is None


def test_turns_and_mirrors_move_input_and_target_together() -> None:
    x = torch.arange(2 * 4 * 4 * 3, dtype=torch.float32).view(2, 1, 4, 4, 3)
    seen = set()
    for seed in range(40):
        a, b = augment_batch(x, -x, np.random.default_rng(seed))
        assert torch.equal(b, -a)  # the same turn for both
        for i in range(2):  # each sample one of the 8 symmetries of the square about z
            options = [torch.rot90(x[i], k, dims=(1, 2)) for k in range(4)]
            options += [torch.flip(o, dims=(1,)) for o in options]
            match = [j for j, o in enumerate(options) if torch.equal(a[i], o)]
            assert match
            seen.add(match[0])
    assert len(seen) == 8


def test_a_strided_truncated_run_learns_resumes_as_one_and_stops_on_cpu_time(data: Path, tmp_path: Path) -> None:
    whole = train(_cfg(data, tmp_path / "whole", steps=4, eval_every=100))
    train(_cfg(data, tmp_path / "parts", steps=2, eval_every=100))
    train(_cfg(data, tmp_path / "parts", steps=4, eval_every=100), resume=True)
    a = [r["loss"] for r in read_csv(tmp_path / "whole" / "train.csv")]
    b = [r["loss"] for r in read_csv(tmp_path / "parts" / "train.csv")]
    np.testing.assert_allclose(a, b, rtol=1e-4)  # the turns drawn per step: a resume repeats them
    _, meta = load_weights(whole["weights"], latent=144)
    assert meta.latent_mean is not None and meta.latent_stats_from.startswith("4 clean training states")
    assert meta.arch == "strided" and "truncated at 3 voxels" in meta.data_recipe and "turns" in meta.data_recipe
    assert float(read_csv(tmp_path / "whole" / "val.csv")[-1]["cpu_s"]) > 0
    fit = train(_cfg(data, tmp_path / "fit", steps=30, train_limit=2, eval_every=1000, checkpoint_every=1000,
                     augment=False, lr=3e-3))
    losses = [r["loss"] for r in read_csv(tmp_path / "fit" / "train.csv")]
    assert np.mean(losses[-3:]) < 0.5 * losses[0], losses  # it learns the truncated, weighted target
    assert fit["samples"] == 60
    brief = train(_cfg(data, tmp_path / "brief", steps=1000, cpu_minutes=1e-6))
    assert brief["stopped"] == "cpu_minutes" and brief["step"] <= 1


def test_the_frozen_encoder_gives_the_shipped_weights_values() -> None:
    enc = make_encoder("cae144", (64, 64, 64))  # the shipped (paper) weights, through the frozen TorchScript
    sdf = np.random.default_rng(1).normal(0.05, 0.05, (64, 64, 64)).astype(np.float32)
    meta = enc.metadata  # type: ignore[attr-defined]
    eager = (enc._model.encode_grid(sdf) - np.float32(meta.latent_mean)) / np.float32(meta.latent_std)
    np.testing.assert_allclose(enc.encode(sdf), eager, rtol=1e-5, atol=1e-5 * float(np.abs(eager).max()))


def test_the_latent_is_standardised_by_the_statistics_in_the_file(data: Path, tmp_path: Path) -> None:
    """``latent_stats`` are the encodings' own mean and std; written into a file (its hash unchanged) the encoder
    gives ``(z - mean) / std`` and decodes back what the raw latent decodes to; bad statistics are refused."""
    torch.manual_seed(0)
    model = make_model("strided", 144, truncation=0.0248)
    path = tmp_path / "w.pt"
    before = save_weights(model, path, grid_bounds=BOUNDS, data_recipe="test", seed=1)
    raw = make_encoder("cae144", (64, 64, 64), weights=path)
    assert not raw.standardised  # type: ignore[attr-defined]
    ds = CAEDataset(data, "train")
    mean, std = latent_stats(model.eval(), ds)
    z = np.stack([raw.encode(ds.clean(i)) for i in range(len(ds))]).astype(np.float64)
    np.testing.assert_allclose(mean, z.mean(axis=0), atol=1e-5)
    np.testing.assert_allclose(std, np.maximum(z.std(axis=0), 1e-6), rtol=1e-4, atol=1e-6)
    after = set_latent_stats(path, mean, std, source="the test's 4 states")
    assert after.weights_sha256 == before.weights_sha256 and after.latent_stats_from == "the test's 4 states"
    enc = make_encoder("cae144", (64, 64, 64), weights=path)
    assert enc.standardised and enc.parameters()["standardised"]  # type: ignore[attr-defined]
    sdf = ds.clean(1)
    zs = enc.encode(sdf)
    zr = raw.encode(sdf)  # two traced encoders agree to float32 rounding; 4 states' std magnifies it
    np.testing.assert_allclose(zs * std + mean, zr, rtol=1e-5, atol=1e-5 * float(np.abs(zr).max()))
    assert np.abs(zs).max() < 3.0 and not np.allclose(zs, zr, atol=0.1)  # scaled, not the raw values
    np.testing.assert_allclose(enc.decode(zs), raw.decode(raw.encode(sdf)), atol=1e-5)
    with pytest.raises(WeightsError, match="latent_std"):
        set_latent_stats(path, mean, np.zeros(144), source="x")
    with pytest.raises(WeightsError, match="latent_mean"):
        set_latent_stats(path, mean[:10], std, source="x")
    assert make_encoder("cae144", (64, 64, 64), weights=path).standardised  # type: ignore[attr-defined]


def test_the_shipped_weights_are_standardised_on_their_training_states() -> None:
    for latent in (144, 256):
        meta = make_encoder(f"cae{latent}", (64, 64, 64)).metadata  # type: ignore[attr-defined]
        assert meta.latent_mean is not None and meta.latent_std is not None
        assert "640 clean train states" in meta.latent_stats_from and min(meta.latent_std) > 0
