"""Fig. 12 (simulation/state/compare.py): the comparison table on unseen states, the surfaces and picture, encode of
a file, and ``deepbuilder cae generate | train | eval | encode`` end to end on tiny sizes.

The CAE rows use a *randomly initialised* CAE saved as a weights file (its figures are bad on purpose: the table's
shape and sanity are under test, not a trained model).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from agent.cli import build_parser, main
from simulation.state.compare import (
    METHODS,
    compare,
    encode_file,
    format_table,
    pick_states,
    run_eval,
    surface_mesh,
)
from simulation.state.data import Recipe, generate, make_sample
from simulation.state.encoders import from_wire, make_encoder
from simulation.state.grid import play_volume_grid
from simulation.worker.scenes.printing_spec import PrintingConfig


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cmp") / "data"
    generate(out, 1, 3, recipe=Recipe(min_segments=1, max_segments=3), workers=1, progress=False)
    return out


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    import torch

    from simulation.state.cae import CAE, save_weights

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("w") / "cae144.pt"
    save_weights(CAE(144), path, grid_bounds=play_volume_grid(PrintingConfig(encoder="none")).bounds,
                 data_recipe="untrained (test)", seed=0)
    return path


def test_the_table_has_every_row_with_sane_values(data: Path, weights: Path) -> None:
    result = compare(data, weights={"cae144": weights, "cae256": None}, count=3, progress=False, keep=[0])
    rows = {r["method"]: r for r in result["rows"]}
    assert list(rows) == ["cae144", "cp1", "cp4", "cp12"] and "cae256" in result["skipped"]
    assert {r["bottleneck"] for r in rows.values()} == {144, 192, 768, 2304}
    assert rows["cae144"]["compression_ratio"] == pytest.approx(99.945, abs=1e-3)
    assert rows["cp12"]["compression_ratio"] == pytest.approx(99.121, abs=1e-3)
    for r in rows.values():
        assert r["states"] == 3
        assert 0.0 <= r["iou"] <= 1.0
        assert r["mse"] > 0 and r["near_mae_mm"] > 0 and r["near_rmse_mm"] >= r["near_mae_mm"]
        assert r["encode_ms_p50"] > 0 and r["decode_ms_p50"] > 0
    assert rows["cp12"]["mse"] < rows["cp4"]["mse"] < rows["cp1"]["mse"]
    assert rows["cp12"]["iou"] > rows["cp1"]["iou"]
    assert result["recon"]["cp4"][0].shape == (64, 64, 64)
    bins = result["by_segments"]["cp4"]
    assert sum(b["states"] for b in bins) == 3 and bins[0]["segments"] == "1-5"
    table = format_table(result)
    assert "CAE-144" in table and "CP-12" in table and "CAE-256: skipped" in table
    assert METHODS == ("cae144", "cae256", "cp1", "cp4", "cp12")


def test_cp4t_is_measured_on_the_sdf_clamped_and_nearer_the_surface_than_cp4(data: Path) -> None:
    result = compare(data, count=3, methods=("cp4", "cp4t"), progress=False)
    rows = {r["method"]: r for r in result["rows"]}
    assert rows["cp4"]["truncation_mm"] is None
    assert rows["cp4t"]["truncation_mm"] == pytest.approx(3e3 * play_volume_grid(PrintingConfig()).spacing.max())
    assert rows["cp4t"]["label"].startswith("CP-4t (SDF clamped to +-25 mm)")
    assert rows["cp4t"]["near_mae_mm"] < rows["cp4"]["near_mae_mm"]  # 7.0 vs 11.2 mm on 200 states (RESULTS)


def test_surface_of_a_sphere() -> None:
    grid = play_volume_grid(PrintingConfig(encoder="none", sdf_shape=(32, 32, 32)))
    x, y, z = np.meshgrid(*grid.axes, indexing="ij")
    c, r = np.array([-0.75, 0.0, 0.2]), 0.1
    sdf = np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) - r
    v, f = surface_mesh(sdf, grid, edge_voxels=1.0)
    assert len(f) > 100
    np.testing.assert_allclose(np.linalg.norm(v - c, axis=1), r, atol=0.5 * grid.spacing.max())
    empty_v, empty_f = surface_mesh(np.ones(grid.shape), grid)
    assert len(empty_f) == 0 and empty_v.shape == (0, 3)
    assert math.isclose(len(v) - len(f) / 2, 2)  # a closed genus-0 surface (Euler: V - E + F = 2)


def test_pick_states_spreads_over_segment_counts() -> None:
    assert pick_states([3, 10, 0, 7], 2) == [1, 2]
    assert pick_states([3, 10, 0, 7], 3) == [1, 0, 2]
    assert pick_states([5], 3) == [0] and pick_states([], 2) == []


def test_run_eval_writes_table_json_and_picture(data: Path, tmp_path: Path) -> None:
    out = run_eval(data, tmp_path / "eval", count=2, pictures=1, edge_voxels=3.0, progress=False)
    assert {"cae144", "cae256"} <= set(out["skipped"]) and [r["method"] for r in out["rows"]] == ["cp1", "cp4",
                                                                                                 "cp12"]
    png = tmp_path / "eval" / "fig12.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    back = json.loads((tmp_path / "eval" / "fig12.json").read_text())
    assert back["states"] == 2 and back["picture"] == str(png)
    assert "CP-4" in (tmp_path / "eval" / "fig12.md").read_text()


def test_encode_an_npy_and_a_mesh_file(tmp_path: Path) -> None:
    import trimesh

    s = make_sample(0, 0, Recipe(min_segments=1, max_segments=1), keep_mesh=True)
    npy = tmp_path / "state.npy"
    np.save(npy, s.sdf)
    wire = encode_file(npy, "cp4")
    z = from_wire(wire, encoder="cp4")
    np.testing.assert_array_equal(z, make_encoder("cp4").encode(s.sdf))
    assert wire["grid"]["shape"] == [64, 64, 64] and wire["source"] == str(npy)
    stl = tmp_path / "state.stl"
    trimesh.Trimesh(s.vertices, s.faces).export(stl)
    mesh_wire = encode_file(stl, "cp1")
    np.testing.assert_allclose(from_wire(mesh_wire), make_encoder("cp1").encode(s.sdf), rtol=1e-3, atol=1e-3)
    np.save(tmp_path / "bad.npy", np.zeros((8, 8, 8)))
    with pytest.raises(ValueError, match="shape"):
        encode_file(tmp_path / "bad.npy", "cp1")


def _other_grid(d: Path, tmp_path: Path) -> Path:
    """A copy of the data folder ``d`` whose manifest says its grid lies 5 cm higher."""
    import shutil

    o = tmp_path / "other"
    shutil.copytree(d, o)
    m = json.loads((o / "manifest.json").read_text())
    m["grid"]["bounds"] = [[v + 0.05 for v in row] for row in m["grid"]["bounds"]]
    (o / "manifest.json").write_text(json.dumps(m))
    return o


def test_cli_generate_train_eval_encode(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d, run, ev = tmp_path / "data", tmp_path / "run", tmp_path / "eval"
    assert main(["cae", "generate", "--out", str(d), "--count", "2", "--val-count", "2", "--max-segments", "1",
                 "--workers", "1", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["train"] == 2
    assert main(["cae", "train", "--data", str(d), "--run-dir", str(run), "--steps", "2", "--batch-size", "2",
                 "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["step"] == 2
    assert main(["cae", "train", "--data", str(d), "--run-dir", str(run), "--steps", "3", "--resume",
                 "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["step"] == 3
    assert main(["cae", "eval", "--data", str(d), "--weights144", str(run / "cae144.pt"), "--weights256", "none",
                 "--count", "2", "--pictures", "1", "--edge-voxels", "3", "--out", str(ev), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "CAE-144" in text and "CP-12" in text and (ev / "fig12.png").exists()
    np.save(tmp_path / "s.npy", np.load(d / "val" / "shard_00000.npy")[0].astype(np.float32))
    out_json = tmp_path / "z.json"
    assert main(["cae", "encode", str(tmp_path / "s.npy"), "--weights", str(run / "cae144.pt"),
                 "--out", str(out_json)]) == 0
    assert from_wire(json.loads(out_json.read_text()), encoder="cae144").shape == (144,)
    capsys.readouterr()
    assert main(["cae", "info", str(run / "cae144.pt")]) == 0
    meta = json.loads(capsys.readouterr().out)[str(run / "cae144.pt")]
    assert meta["latent"] == 144 and meta["metrics"]["steps"] == 3 and len(meta["weights_sha256"]) == 64
    (tmp_path / "junk.pt").write_bytes(b"not a weights file")
    with pytest.raises(SystemExit, match=r"cae info: .*junk\.pt: expected a torch weights file"):
        main(["cae", "info", str(tmp_path / "junk.pt")])
    # standardise: the statistics of the val states, to another file; the sha256 of the weights stays
    capsys.readouterr()
    assert main(["cae", "standardise", str(run / "cae144.pt"), "--data", str(d), "--split", "val",
                 "--out", str(tmp_path / "std.pt")]) == 0
    said = json.loads(capsys.readouterr().out)
    assert said["states"] == 2 and said["sha256"] == meta["weights_sha256"]
    assert make_encoder("cae144", weights=tmp_path / "std.pt").parameters()["standardised"]
    with pytest.raises(SystemExit, match=r"cae standardise: .*grid mismatch"):  # data on another grid
        main(["cae", "standardise", str(tmp_path / "std.pt"), "--data", str(_other_grid(d, tmp_path))])
    with pytest.raises(SystemExit, match="cae generate"):
        main(["cae", "generate", "--out", str(d), "--count", "1", "--workers", "1", "--no-progress"])
    with pytest.raises(SystemExit, match="cae train"):
        main(["cae", "train", "--data", str(tmp_path / "missing"), "--run-dir", str(tmp_path / "r2"),
              "--no-progress"])


def test_cli_help_shows_the_defaults() -> None:
    import argparse

    def children(p: argparse.ArgumentParser, dest: str) -> dict[str, argparse.ArgumentParser]:
        action = next(a for a in p._actions if a.dest == dest)
        assert isinstance(action.choices, dict)
        return action.choices

    cae = children(children(build_parser(), "cmd")["cae"], "cae_cmd")
    assert set(cae) == {"generate", "train", "eval", "info", "encode", "standardise"}
    train = cae["train"].format_help()
    assert "momentum" in train and "(default: 0.7)" in train and "default: 0.02 for sgd" in train
    assert "(default: 2)" in cae["generate"].format_help()  # --workers
    assert "(default: 50)" in cae["eval"].format_help()
