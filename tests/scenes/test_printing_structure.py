"""The ``printing`` scene's structure-relative pose action (``pose_height="structure"``): the action's height value
is the candidate's depth into what lies under it, so that the candidate meets the table, a block or the last
segment wherever the TCP stands. Real scenes (pybullet rays, the geometry library's printability)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from simulation.sim.pose_action import box_corners, box_underside, held_box_extent, lean
from simulation.sim.printing_cell import action_at, action_into
from simulation.worker.scenes.printing import ActArgs, PrintingConfig, PrintingScene, ResetArgs

SIZE = (0.09, 0.09, 0.09)


def make(tmp_path: Path, **cfg: object) -> PrintingScene:
    base: dict[str, object] = {"encoder": "none", "material": "rigid", "action_mode": "pose",
                               "pose_height": "structure", "initial_blocks": (1, 1)}
    base.update(cfg)
    return PrintingScene(PrintingConfig(**base), tmp_path)  # type: ignore[arg-type]


def test_box_underside_upright_and_leaning() -> None:
    xy = np.array([[0.0, 0.0], [0.04, -0.04], [0.05, 0.0], [0.0, 0.1]])
    upright = box_underside(np.eye(3), SIZE, xy)
    assert upright[:2] == pytest.approx([-0.045, -0.045]) and np.isnan(upright[2:]).all()
    tilt = math.radians(30.0)
    r = lean(tilt, 0.0)  # the box's z axis leans towards +x
    centre = box_underside(r, SIZE, np.zeros((1, 2)))[0]
    assert centre == pytest.approx(-0.045 / math.cos(tilt))
    corners = box_corners(r, SIZE)
    below = box_underside(r, SIZE, corners[:, :2])
    assert below.min() == pytest.approx(corners[:, 2].min())  # on a corner's line the underside is its lowest
    grid, lowest = held_box_extent(r, SIZE, samples=9)
    on_grid = box_underside(r, SIZE, grid)
    assert lowest < np.nanmin(on_grid) < lowest + 1e-3  # a grid line passes near, not through, the lowest edge
    assert np.isnan(on_grid).sum() < len(grid) / 2  # a leaning box still covers most of its bounding rectangle


def test_a_print_lands_on_the_block_then_on_the_segment(tmp_path: Path) -> None:
    s = make(tmp_path, volume_height=0.1)  # the segment rises above the play volume: rays must start above it
    r = s.reset(ResetArgs(seed=3))
    x, y, zc = r["blocks"][0]["position"]
    top = zc + 0.045
    act = action_into(s.cfg, x, y, 0.01)
    first = s.act(ActArgs(action=act))
    assert first["printable"] and first["segment_count"] == 1
    assert first["tcp_pose"]["position"][2] == pytest.approx(top + 0.045 - 0.01, abs=1e-3)
    assert first["height_gain"] == pytest.approx(0.08, abs=2e-3)
    second = s.act(ActArgs(action=act))  # the very same action: now it meets the segment
    s.close()
    assert second["printable"] and second["segment_count"] == 2
    assert second["tcp_pose"]["position"][2] == pytest.approx(first["height_after"] + 0.045 - 0.01, abs=2e-3)
    assert second["height_gain"] > 0.07


def test_the_table_supports_only_with_permission_to_seed(tmp_path: Path) -> None:
    out = {}
    for allowed in (True, False):
        s = make(tmp_path / str(allowed), seed_on_table=allowed)
        s.reset(ResetArgs(seed=5))
        out[allowed] = s.act(ActArgs(action=action_into(s.cfg, -0.95, 0.2, 0.005)))
        s.close()
    assert out[True]["tcp_pose"]["position"][2] == pytest.approx(0.045 - 0.005, abs=1e-3)
    assert out[True]["printable"]
    assert not out[False]["printable"] and out[False]["printability_reason"] == "no_intersection"


def test_a_leaning_candidate_still_meets_the_table(tmp_path: Path) -> None:
    s = make(tmp_path)
    s.reset(ResetArgs(seed=5))
    a = action_into(s.cfg, -0.95, 0.2, 0.01)
    a[3] = 0.5  # a 22.5 deg lean: the lowest edge, not the centre, touches first
    info = s.act(ActArgs(action=a))
    s.close()
    assert info["tcp_tilt"] == pytest.approx(math.radians(22.5), abs=1e-6)
    assert info["printability_reason"] not in ("no_intersection", "intersection_too_small")
    t = math.radians(22.5)  # the lowest edge reaches 45 mm (cos t + sin t) below the centre, and sinks 10 mm
    assert info["tcp_pose"]["position"][2] == pytest.approx(0.045 * (math.cos(t) + math.sin(t)) - 0.01, abs=1e-4)


def test_config_and_helpers_refuse_what_does_not_fit(tmp_path: Path) -> None:
    with pytest.raises(ValidationError, match="pose_embed_range"):
        PrintingConfig(pose_embed_range=(0.02, 0.01))
    with pytest.raises(ValidationError, match="expected action_mode pose with pose_height structure"):
        PrintingConfig(pose_height="structure")  # the joint action has no height value to read
    cfg = PrintingConfig(action_mode="pose", pose_height="structure")
    with pytest.raises(ValueError, match="pose_height table"):
        action_at(cfg, -0.75, 0.0, 0.1)
    with pytest.raises(ValueError, match="pose_height structure"):
        action_into(PrintingConfig(action_mode="pose"), -0.75, 0.0, 0.01)
    with pytest.raises(ValueError, match="within the action's range"):
        action_into(cfg, -0.75, 0.0, 0.2)


def test_a_sliver_printed_on_the_column_links_to_it_and_stays(tmp_path: Path) -> None:
    """A sliver (a candidate half sunk into the block's edge, 6 cm off its centre: 29 % of it printed) links to the
    block and stays.
    The fault it guards against: a sliver's 20 mm particles lay 31 mm from the column's, beyond the 30 mm links, so
    that it linked to nothing and fell 24 cm in one settle (three such falls took a structure 16 cm under the table).
    The play that found it no longer makes slivers with the structure action (its slivers came from a height
    lookup that saw through a block under the arm, fixed; the nozzle itself may not enter the block), so the sliver
    is placed here with a TCP height."""
    s = make(tmp_path, material="ninjaflex", pose_height="table")
    start = s.reset(ResetArgs(seed=5))
    block = start["blocks"][0]
    x, y = block["position"][:2]
    top = block["position"][2] + block["size"][2] / 2
    yaw, off, sunk = block["yaw"], 0.06, 0.5 * SIZE[2]
    tcp = (x + off * math.cos(yaw), y + off * math.sin(yaw), top - sunk + SIZE[2] / 2)
    info = s.act(ActArgs(action=action_at(s.cfg, *tcp, rotation=yaw)))
    st = s.structure
    links = [st.system.links(g.cluster) for g in st.segments]
    assert info["printable"] and info["segment_count"] == 1
    assert info["segment_volume"] < 0.35 * float(np.prod(SIZE))  # a sliver, what this test is about
    assert all(n > 0 for n in links)
    assert info["displacement_max"] < 0.01  # nothing fell
    assert info["height_gain"] > 0.015 and s.check_health() is None
    s.close()


def test_the_heights_observation_shows_where_the_block_stands_and_what_was_printed(tmp_path: Path) -> None:
    from simulation.state.encoders import from_wire

    s = make(tmp_path, encoder="heights16")
    r = s.reset(ResetArgs(seed=3))
    x, y, _ = r["blocks"][0]["position"]
    (fx, fy), (sx, sy) = s.cfg.field_center, s.cfg.field_size
    cell = (int((x - fx + sx / 2) / sx * 16), int((y - fy + sy / 2) / sy * 16))
    z0 = from_wire(r["observation"], encoder="heights16").reshape(16, 16)
    assert z0[cell] == pytest.approx(0.09, abs=0.005) and z0.max() == pytest.approx(0.09, abs=0.005)
    info = s.act(ActArgs(action=action_into(s.cfg, x, y, 0.01)))
    s.close()
    z1 = from_wire(info["observation"], encoder="heights16").reshape(16, 16)
    assert info["printable"]
    assert z1[cell] == pytest.approx(info["height_after"], abs=0.005) and z1[cell] > z0[cell] + 0.07


def test_where_the_arm_stands_does_not_move_a_print(tmp_path: Path) -> None:
    """The structure-relative height reads the state mesh, not rays in the physics world: with the arm at home its
    upper arm hung over this block, the rays looked through it from below the link's box, started inside the block
    and read the table (a TCP 4 cm too low); after a collision check had left the arm elsewhere they read the block.
    The same action now gives the same pose wherever the arm stands (the dry run of a design built other segments
    than its plan because of this)."""
    s = make(tmp_path, initial_blocks=(1, 3))
    s.reset(ResetArgs(seed=5))
    a = np.clip(np.random.default_rng(2).uniform(-1, 1, size=7), -1, 1)
    at_home = s.pcell.resolve(a)
    assert at_home.joints is not None
    zs = [at_home.position[2]]
    rng = np.random.default_rng(0)
    for q in [at_home.joints, *(at_home.joints + rng.normal(0, 0.3, 6) for _ in range(3))]:
        s.pcell.cell.set_joints(q)
        zs.append(s.pcell.resolve(a).position[2])
    s.close()
    assert len(set(zs)) == 1  # bit-equal
    assert zs[0] > 0.08  # on the block (0.09 m) less the action's depth, not on the table
