"""Physics of the block_drop world (real pybullet, DIRECT)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from services.errors import InvalidInput
from services.schemas import Pose
from simulation.sim import world
from simulation.sim.heightfield import PlayField, height_field
from simulation.worker.scenes.base import NoArgs
from simulation.worker.scenes.block_drop import BlockDropConfig, BlockDropScene, DropArgs, ResetArgs, ScreenshotArgs


@pytest.fixture
def scene(tmp_path: Path) -> Iterator[BlockDropScene]:
    s = BlockDropScene(BlockDropConfig(), tmp_path)
    yield s
    s.close()


def drop(scene: BlockDropScene, x: float, y: float, z: float, yaw: float = 0.0, **kw: float) -> dict:
    quat = list(p.getQuaternionFromEuler((0.0, 0.0, yaw)))
    return scene.drop(DropArgs(pose=Pose(position=[x, y, z], quaternion=quat), **kw))


def tilt_deg(quat: np.ndarray) -> float:
    """Angle between the block's z axis and the world's z axis."""
    m = np.array(p.getMatrixFromQuaternion(list(quat))).reshape(3, 3)
    return math.degrees(math.acos(min(1.0, abs(m[2, 2]))))


def test_block_dropped_flat_from_2cm_onto_another_rests_on_it(scene: BlockDropScene) -> None:
    first = drop(scene, 0.1, -0.1, 0.04 + 0.02)
    assert first["rested"]
    assert first["pose"]["position"][2] == pytest.approx(0.04, abs=0.002)
    second = drop(scene, 0.1, -0.1, 0.08 + 0.04 + 0.02, yaw=0.1)
    assert second["rested"] and second["sim_time_s"] < 2.0
    pos = np.asarray(second["pose"]["position"])
    assert pos[2] == pytest.approx(0.12, abs=0.002)
    assert np.linalg.norm(pos[:2] - [0.1, -0.1]) < 0.005
    assert tilt_deg(np.asarray(second["pose"]["quaternion"])) < 1.0
    base = scene.state(NoArgs())["blocks"][0]
    assert np.linalg.norm(np.asarray(base["position"]) - [0.1, -0.1, 0.04]) < 0.005  # not knocked away
    assert second["max_height"] == pytest.approx(0.16, abs=0.003)


def test_height_field_cells_under_blocks(scene: BlockDropScene) -> None:
    drop(scene, 0.05, 0.05, 0.06)  # centred on cell (6, 6): only that centre lies under it
    drop(scene, 0.05, 0.05, 0.14)
    drop(scene, -0.3, 0.3, 0.06)  # on the corner of cells (2..3, 8..9): four centres under it
    h = np.asarray(scene.state(NoArgs())["height_field"])
    assert h.shape == (12, 12)
    assert h[6, 6] == pytest.approx(0.16, abs=0.003)
    for i, j in ((2, 8), (2, 9), (3, 8), (3, 9)):
        assert h[i, j] == pytest.approx(0.08, abs=0.003), (i, j)
    others = np.ones_like(h, dtype=bool)
    others[6, 6] = others[2:4, 8:10] = False
    assert np.all(h[others] == 0.0)


def test_height_field_looks_through_ignored_bodies() -> None:
    client = world.connect()
    try:
        world.create_table(client)
        block = world.create_block(client, world.BlockSpec(), (0.05, 0.05, 0.04))
        lid = world.create_block(client, world.BlockSpec(size=(2.0, 2.0, 0.02), mass=0.0), (0.0, 0.0, 1.0))
        field = PlayField()
        assert np.allclose(height_field(client, field), 1.01, atol=1e-3)
        seen = height_field(client, field, ignore=[lid])
        assert seen[6, 6] == pytest.approx(0.08, abs=1e-3) and seen.sum() == pytest.approx(0.08, abs=1e-3)
        del block
    finally:
        world.disconnect(client)


def test_reset_with_seed_replays_the_same_random_blocks(tmp_path: Path) -> None:
    poses = []
    for _ in range(2):
        s = BlockDropScene(BlockDropConfig(), tmp_path)
        out = s.reset(ResetArgs(seed=11, random_blocks=5))
        poses.append(np.array([np.r_[b["position"], b["quaternion"]] for b in out["blocks"]]))
        s.close()
    assert poses[0].shape == (5, 7)
    np.testing.assert_allclose(poses[0], poses[1], atol=1e-9)
    s = BlockDropScene(BlockDropConfig(), tmp_path)
    other = s.reset(ResetArgs(seed=12, random_blocks=5))
    assert not np.allclose(poses[0][:, :2], [b["position"][:2] for b in other["blocks"]])
    assert s.reset(ResetArgs(seed=12))["blocks"] == []
    s.close()


def test_mass_friction_restitution_are_configured_and_matter(tmp_path: Path) -> None:
    bouncy = BlockDropScene(BlockDropConfig(block_mass=1.5, friction=0.3, restitution=0.9), tmp_path)
    dull = BlockDropScene(BlockDropConfig(restitution=0.0), tmp_path)
    try:
        r_b = drop(bouncy, 0.0, 0.0, 0.5)
        info = p.getDynamicsInfo(bouncy.blocks[0], -1, physicsClientId=bouncy.client)
        assert info[0] == pytest.approx(1.5) and info[1] == pytest.approx(0.3) and info[5] == pytest.approx(0.9)
        r_d = drop(dull, 0.0, 0.0, 0.5)
        assert r_d["rested"] and r_b["steps"] > r_d["steps"] + 24  # bouncing takes longer to settle
    finally:
        bouncy.close()
        dull.close()


def test_drop_stops_at_the_time_cap(scene: BlockDropScene) -> None:
    out = drop(scene, 0.0, 0.0, 1.5, max_time_s=0.1)
    assert not out["rested"] and out["steps"] == 24


def test_overlapping_drop_and_too_many_blocks_are_refused(tmp_path: Path) -> None:
    s = BlockDropScene(BlockDropConfig(max_blocks=2), tmp_path)
    try:
        drop(s, 0.0, 0.0, 0.06)
        with pytest.raises(InvalidInput, match="overlaps"):
            drop(s, 0.05, 0.0, 0.06)
        with pytest.raises(InvalidInput, match="table"):
            drop(s, 0.4, 0.4, 0.01)
        drop(s, 0.4, 0.4, 0.06)
        with pytest.raises(InvalidInput, match="max_blocks"):
            drop(s, -0.4, -0.4, 0.06)
        assert len(s.blocks) == 2
    finally:
        s.close()


@pytest.mark.parametrize("pos", [(1e300, 0.0, 0.1), (0.0, 0.0, 1e5), (0.0, 0.0, -50.0), (3.9, 0.0, 0.1)])
def test_drop_outside_the_world_is_refused_not_a_fault(scene: BlockDropScene, pos: tuple[float, ...]) -> None:
    """A pose the world would lose at once (flying off, below the floor) is bad input, not a faulty simulation
    that gets the instance reset."""
    with pytest.raises(InvalidInput, match="position within"):
        drop(scene, *pos)
    assert scene.blocks == [] and scene.check_health() is None
    assert drop(scene, 2.7, 0.0, 0.1)["rested"]  # inside the drop box, off the table: lands on the floor
    assert scene.check_health() is None


def test_huge_quaternion_components_are_normalised_without_overflow(scene: BlockDropScene) -> None:
    out = scene.drop(DropArgs(pose=Pose(position=[0.0, 0.0, 0.2], quaternion=[1.7e308, 1.7e308, 1e300, 0.0])))
    assert out["rested"] and scene.check_health() is None
    assert sum(c * c for c in out["pose"]["quaternion"]) == pytest.approx(1.0)


def test_block_off_the_table_lands_on_the_floor_and_is_healthy(scene: BlockDropScene) -> None:
    out = drop(scene, 1.2, 0.0, 0.1)  # beyond the 1.6 m table's edge
    assert out["rested"] and out["pose"]["position"][2] == pytest.approx(-0.75 + 0.04, abs=0.003)
    assert scene.check_health() is None
    assert out["max_height"] == 0.0


def test_check_health_reports_bodies_flying_off_and_nan(scene: BlockDropScene) -> None:
    drop(scene, 0.0, 0.0, 0.06)
    p.resetBasePositionAndOrientation(scene.blocks[0], (0, 0, 50.0), (0, 0, 0, 1), physicsClientId=scene.client)
    assert "left the world" in str(scene.check_health())
    poses = np.zeros((2, 7))
    poses[1, 2] = np.nan
    assert "non-finite" in str(world.fault_reason(poses, (-1, -1, -1), (1, 1, 1)))


def test_screenshot_is_a_png_of_the_asked_size(scene: BlockDropScene) -> None:
    from PIL import Image

    drop(scene, 0.0, 0.0, 0.06)
    out = scene.screenshot(ScreenshotArgs(width=80, height=60))
    img = Image.open(out["path"])
    assert img.size == (80, 60) and Path(out["path"]).parent == scene.session_dir
    arr = np.asarray(img)
    assert arr.std() > 5  # not a blank image
    named = scene.screenshot(ScreenshotArgs(width=16, height=16, name="final"))
    assert named["file"] == "final.png"
    with pytest.raises(ValueError):
        ScreenshotArgs(name="../x")
