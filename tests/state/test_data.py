"""Training data of the state CAE (simulation/state/data.py): the scene's grid, deterministic states, the paper's
augmentations kept in the volume, shards and manifest, noise on inputs only.

Most tests use a 16^3 grid and few segments (the recipe's ``config`` overrides the scene config), so that a state
takes a fraction of a second; the grid test builds the real scene once.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from simulation.state.data import (
    FORMAT,
    NOISE_STD,
    Augmentation,
    CAEDataset,
    Recipe,
    allowed_box,
    augment_solid,
    fit_augmentation,
    generate,
    load_manifest,
    make_sample,
    warp_points,
)
from simulation.state.grid import play_volume_grid, state_sdf
from simulation.worker.scenes.printing_spec import PrintingConfig

TINY = Recipe(config={"material": "rigid", "sdf_shape": (16, 16, 16)}, max_segments=3)


def test_the_grid_is_the_scenes(tmp_path: Path) -> None:
    from simulation.worker.scenes.printing import PrintingScene

    cfg = PrintingConfig(encoder="none", material="rigid")
    scene = PrintingScene(cfg, tmp_path)
    try:
        grid = play_volume_grid(cfg)
        assert grid.shape == scene.grid.shape == (64, 64, 64)
        np.testing.assert_array_equal(grid.bounds, scene.grid.bounds)
        np.testing.assert_array_equal(grid.bounds, [[-1.0, -0.25, -0.02], [-0.5, 0.25, 0.5]])
        # the same SDF as the scene's own for its start structure
        np.testing.assert_array_equal(state_sdf(*scene.structure.mesh(), grid), scene._sdf())
    finally:
        scene.close()
    other = PrintingConfig(encoder="none", field_center=(0.1, 0.2), field_size=(0.3, 0.4), volume_height=0.25,
                           sdf_shape=(16, 20, 24), block_region=(0.2, 0.2))
    g = play_volume_grid(other)
    assert g.shape == (16, 20, 24)
    np.testing.assert_allclose(g.bounds, [[-0.05, 0.0, -0.02], [0.25, 0.4, 0.25]])


def test_empty_state_sdf_is_the_diagonal() -> None:
    grid = play_volume_grid(PrintingConfig(encoder="none", sdf_shape=(8, 8, 8)))
    sdf = state_sdf(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), grid)
    assert sdf.shape == (8, 8, 8) and sdf.dtype == np.float32
    assert np.all(sdf == pytest.approx(float(np.linalg.norm(grid.bounds[1] - grid.bounds[0])), rel=1e-6))


def test_generation_is_deterministic_per_seed_and_index() -> None:
    a = make_sample(0, 3, TINY)
    b = make_sample(0, 3, TINY)
    np.testing.assert_array_equal(a.sdf, b.sdf)
    assert a.record() == b.record()
    assert a.sdf.shape == (16, 16, 16) and a.sdf.dtype == np.float32
    assert 0 <= a.segments <= a.target_segments <= 3 and a.blocks >= 1
    others = [make_sample(1, 3, TINY).sdf, make_sample(0, 4, TINY).sdf]
    assert all(not np.array_equal(a.sdf, o) for o in others)
    assert np.any(a.sdf < 0) and np.any(a.sdf > 0)  # a solid inside the grid


def test_segment_counts_cover_the_range() -> None:
    recipe = Recipe(config=TINY.config, min_segments=2, max_segments=2, augment_share=0.0)
    s = make_sample(0, 0, recipe, keep_mesh=True)
    assert s.target_segments == 2 and s.segments == 2 and s.augmentation is None
    assert s.vertices is not None
    box = allowed_box(play_volume_grid(recipe.printing_config()), recipe.margin)
    assert np.all(s.vertices >= box[0] - 1e-9) and np.all(s.vertices <= box[1] + 1e-9)


def test_warp_points_scale_twist_bend() -> None:
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-0.2, 0.2, (50, 2)), rng.uniform(0.0, 0.5, 50)])
    p[:5, 2] = 0.0
    np.testing.assert_allclose(warp_points(p, Augmentation()), p, atol=1e-15)  # identity
    s = warp_points(p, Augmentation(scale=(1.1, 0.9, 1.2), axis=(0.05, -0.05)))
    np.testing.assert_allclose(s[:, 0] - 0.05, 1.1 * (p[:, 0] - 0.05))
    np.testing.assert_allclose(s[:, 2], 1.2 * p[:, 2])
    t = warp_points(p, Augmentation(twist=0.8))  # a rotation about z by 0.8 z: radii and heights kept
    np.testing.assert_allclose(np.hypot(t[:, 0], t[:, 1]), np.hypot(p[:, 0], p[:, 1]))
    np.testing.assert_allclose(t[:, 2], p[:, 2])
    ang = np.arctan2(t[:, 1], t[:, 0]) - np.arctan2(p[:, 1], p[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * ang)), 0.8 * p[:, 2], atol=1e-12)
    b = warp_points(p, Augmentation(bend=0.6, bend_dir=0.0))
    np.testing.assert_allclose(b[:5], p[:5], atol=1e-15)  # z = 0 stays
    axis = np.array([[0.0, 0.0, 0.5]])  # the axis: arc length kept, bent towards +x
    bent = warp_points(axis, Augmentation(bend=0.6, bend_dir=0.0))[0]
    r = 1 / 0.6
    np.testing.assert_allclose(bent, [r * (1 - math.cos(0.3)), 0.0, r * math.sin(0.3)], atol=1e-12)


def test_augmentation_changes_the_state_and_stays_in_the_volume() -> None:
    base = Recipe(config=TINY.config, min_segments=3, max_segments=3, augment_share=0.0)
    aug = Recipe(config=TINY.config, min_segments=3, max_segments=3, augment_share=1.0)
    plain, warped = make_sample(5, 0, base), make_sample(5, 0, aug, keep_mesh=True)
    assert plain.segments == warped.segments and plain.blocks == warped.blocks  # the same structure
    assert warped.augmentation is not None and plain.augmentation is None
    assert not np.allclose(plain.sdf, warped.sdf, atol=1e-3)
    grid = play_volume_grid(aug.printing_config())
    box = allowed_box(grid, aug.margin)
    assert warped.vertices is not None
    assert np.all(warped.vertices >= box[0] - 1e-9) and np.all(warped.vertices <= box[1] + 1e-9)


def test_too_strong_augmentation_is_shrunk_into_the_volume() -> None:
    import manifold3d as m3d

    cfg = PrintingConfig(encoder="none")
    grid = play_volume_grid(cfg)
    box = allowed_box(grid, 0.01)
    # a 0.1 x 0.1 x 0.4 m column near the field's edge
    solid = m3d.Manifold.cube((0.1, 0.1, 0.4), True).translate((-0.75 + 0.12, 0.0, 0.2))
    strong = Augmentation(scale=(1.3, 1.3, 1.3), twist=2.0, bend=2.5, bend_dir=0.0, axis=(-0.75, 0.0))
    assert not np.all(np.asarray(augment_solid(solid, strong, 0.02).bounding_box())[3:] <= box[1])
    recipe = Recipe(shrink_tries=6)
    out, used, k = fit_augmentation(solid, strong, recipe, box)
    assert used is not None and k >= 1
    lo, hi = np.asarray(out.bounding_box()).reshape(2, 3)
    assert np.all(lo >= box[0] - 1e-9) and np.all(hi <= box[1] + 1e-9)
    assert lo[2] == pytest.approx(0.0, abs=1e-9)  # still on the table
    # twisting keeps the volume, scaling multiplies it (bending by 1 - u * curvature, u the offset along it)
    tw = Augmentation(scale=(1.1, 0.9, 1.05), twist=1.0, axis=(-0.75 + 0.12, 0.0))
    assert augment_solid(solid, tw, 0.02).volume() == pytest.approx(solid.volume() * 1.1 * 0.9 * 1.05, rel=0.01)
    none_fits = Recipe(shrink_tries=0)
    out0, used0, _ = fit_augmentation(solid, strong, none_fits, box)
    assert used0 is None and out0.volume() == pytest.approx(solid.volume())


def test_shards_and_manifest_round_trip(tmp_path: Path) -> None:
    out = tmp_path / "data"
    m = generate(out, 5, 2, seed=3, val_seed=7, recipe=TINY, workers=1, shard_size=2, progress=False)
    disk = load_manifest(out)
    assert disk == json.loads(json.dumps(m))
    assert disk["format"] == FORMAT and disk["dtype"] == "float16"
    assert disk["grid"]["shape"] == [16, 16, 16]
    np.testing.assert_array_equal(disk["grid"]["bounds"], play_volume_grid(TINY.printing_config()).bounds)
    assert Recipe.from_dict(disk["recipe"]) == TINY
    train, val = disk["splits"]["train"], disk["splits"]["val"]
    assert (train["seed"], train["count"], val["seed"], val["count"]) == (3, 5, 7, 2)
    assert [s["count"] for s in train["shards"]] == [2, 2, 1] and [s["first"] for s in train["shards"]] == [0, 2, 4]
    import hashlib

    for s in train["shards"] + val["shards"]:
        path = out / s["file"]
        assert hashlib.sha256(path.read_bytes()).hexdigest() == s["sha256"]
        assert np.load(path).dtype == np.float16
    assert (out / "train" / "shard_00000.npy").stat().st_size == 128 + 2 * 16**3 * 2
    ds = CAEDataset(out, "train", noise_std=0.0)
    assert len(ds) == 5 and ds.grid_shape == (16, 16, 16)
    for i in range(5):
        want = make_sample(3, i, TINY)
        np.testing.assert_array_equal(ds.clean(i), want.sdf.astype(np.float16).astype(np.float32))
        assert ds.record(i) == json.loads(json.dumps(want.record()))
    vs = CAEDataset(out, "val", noise_std=0.0)
    np.testing.assert_array_equal(vs.clean(1), make_sample(7, 1, TINY).sdf.astype(np.float16).astype(np.float32))
    with pytest.raises(FileExistsError):
        generate(out, 1, 1, recipe=TINY, workers=1, progress=False)
    with pytest.raises(ValueError, match="validation seed"):
        generate(tmp_path / "x", 1, 1, seed=4, val_seed=4, recipe=TINY, workers=1, progress=False)
    with pytest.raises(ValueError, match=r"manifest\.json"):
        load_manifest(tmp_path)


def test_workers_make_the_same_shards(tmp_path: Path) -> None:
    one = generate(tmp_path / "one", 3, 1, recipe=TINY, workers=1, shard_size=2, progress=False)
    two = generate(tmp_path / "two", 3, 1, recipe=TINY, workers=2, shard_size=2, progress=False)
    assert [s["sha256"] for s in one["splits"]["train"]["shards"]] == \
        [s["sha256"] for s in two["splits"]["train"]["shards"]]
    assert one["splits"]["val"]["samples"] == two["splits"]["val"]["samples"]
    assert two["timing"]["workers"] == 2 and two["timing"]["states_per_s"] > 0


def test_noise_is_on_the_inputs_only(tmp_path: Path) -> None:
    out = tmp_path / "data"
    generate(out, 2, 1, recipe=TINY, workers=1, progress=False)
    ds = CAEDataset(out, "train", noise_seed=1)
    assert ds.noise_std == NOISE_STD
    x, y = ds[0]
    assert tuple(x.shape) == tuple(y.shape) == (1, 16, 16, 16)
    np.testing.assert_array_equal(y.numpy()[0], ds.clean(0))  # the target is clean
    noise = (x - y).numpy()
    assert abs(float(noise.std()) - NOISE_STD) < 0.1 * NOISE_STD and abs(float(noise.mean())) < 1e-4
    again, _ = ds[0]
    np.testing.assert_array_equal(again.numpy(), x.numpy())  # reproducible
    ds.set_epoch(1)
    fresh, _ = ds[0]
    assert not np.array_equal(fresh.numpy(), x.numpy())  # fresh each epoch
    xb, yb = ds.batch([0, 1])
    assert tuple(xb.shape) == tuple(yb.shape) == (2, 1, 16, 16, 16)
    quiet = CAEDataset(out, "train", noise_std=0.0)
    qx, qy = quiet[1]
    np.testing.assert_array_equal(qx.numpy(), qy.numpy())
    with pytest.raises(IndexError):
        ds.clean(2)
    assert len(CAEDataset(out, "train", limit=1)) == 1


def test_recipe_validation() -> None:
    with pytest.raises(ValueError, match="max_segments"):
        Recipe(min_segments=4, max_segments=3)
    with pytest.raises(ValueError, match="augment_share"):
        Recipe(augment_share=1.5)
    with pytest.raises(ValueError, match="unknown"):
        Recipe.from_dict({"segments": 3})
    assert "material rigid" in Recipe().describe() and Recipe().printing_config().encoder == "none"
