"""The UR10 cell: home is free; poses are classed self / static / dynamic like the paper's staged checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulation.sim.cell import Cell, CellSpec

PI = math.pi
BLOCK = (0.12, 0.12, 0.08)
#: a pose with the gripper pointing down over the play field, about 7 cm above the table
OVER_FIELD = (0.0, -1.0, 1.5, -2.0, -1.57, 0.0)


@pytest.fixture(scope="module")
def cell():
    c = Cell(payload=BLOCK)
    yield c
    c.close()


def test_home_is_free_and_above_the_block_source(cell: Cell) -> None:
    assert cell.check(cell.spec.home).cls == "none"
    tcp = cell.tcp_pose(cell.spec.home)
    assert tcp[2, 2] == pytest.approx(-1.0, abs=1e-6)  # gripper points down
    top = cell.source_center[2] + cell.source_size[2] / 2
    assert tcp[0, 3] == pytest.approx(cell.source_center[0]) and tcp[1, 3] == pytest.approx(cell.source_center[1])
    # the clearance is kept below the payload's largest half extent, whatever way it is held
    assert tcp[2, 3] - max(BLOCK) / 2 - top == pytest.approx(cell.spec.source_clearance)


def test_arm_into_the_table_is_static(cell: Cell) -> None:
    res = cell.check((0.0, PI / 2, 0.0, 0.0, 0.0, 0.0))
    assert res.cls == "static" and "table" in res.hits


def test_folded_elbow_is_self(cell: Cell) -> None:
    res = cell.check((0.0, -1.0, PI, 0.0, 0.0, 0.0))
    assert res.cls == "self"
    assert all(h.startswith("self:") for h in res.hits)


def test_self_wins_over_static(cell: Cell) -> None:
    res = cell.check((0.0, PI / 2, PI, 0.0, 0.0, 0.0))  # folded and into the table
    assert res.cls == "self"


def test_safety_planes_are_static() -> None:
    up = (0.0, -PI / 2, 0.0, -PI / 2, 0.0, 0.0)  # TCP about 1.43 m high
    low_top = Cell(CellSpec(plane_top_z=1.2), payload=BLOCK)
    try:
        res = low_top.check(up)
        assert res.cls == "static" and res.hits == ("plane_top",)
    finally:
        low_top.close()
    normal = Cell(payload=BLOCK)
    try:
        assert normal.check(up).cls == "none"
    finally:
        normal.close()


def test_the_block_source_is_static(cell: Cell) -> None:
    # home, lowered onto the source: the held block goes into it
    q = np.array(cell.spec.home)
    q[1] += 0.25
    q[2] -= 0.0
    res = cell.check(q)
    assert res.cls == "static" and "block_source" in res.hits


def test_placed_boxes_are_dynamic(cell: Cell) -> None:
    assert cell.check(OVER_FIELD).cls == "none"
    tcp = cell.tcp_pose(OVER_FIELD)[:3, 3]
    cell.set_dynamic_boxes([BLOCK], np.array([[tcp[0], tcp[1], tcp[2] - 0.05, 0, 0, 0, 1]]))
    try:
        res = cell.check(OVER_FIELD)
        assert res.cls == "dynamic" and res.hits == ("dynamic:0",)
        assert cell.dynamic_count == 1
    finally:
        cell.clear_dynamic()
    assert cell.check(OVER_FIELD).cls == "none"


def test_a_block_just_below_does_not_collide(cell: Cell) -> None:
    from scipy.spatial.transform import Rotation

    tcp = cell.tcp_pose(OVER_FIELD)
    quat = Rotation.from_matrix(tcp[:3, :3]).as_quat()
    # the held block's bottom face 0.5 mm above the top of a placed block of the same orientation
    below = tcp[:3, 3] + tcp[:3, 2] * (BLOCK[2] + 5e-4)
    cell.set_dynamic_boxes([BLOCK], np.array([[*below, *quat]]))
    try:
        assert cell.check(OVER_FIELD).cls == "none"
        # 5 mm lower it is inside
        deeper = tcp[:3, 3] + tcp[:3, 2] * (BLOCK[2] - 5e-3)
        cell.set_dynamic_boxes([BLOCK], np.array([[*deeper, *quat]]))
        assert cell.check(OVER_FIELD).cls == "dynamic"
    finally:
        cell.clear_dynamic()


def test_dynamic_mesh_obstacle(cell: Cell) -> None:
    tcp = cell.tcp_pose(OVER_FIELD)[:3, 3]
    import trimesh

    box = trimesh.creation.box((0.3, 0.3, 0.3))
    box.apply_translation(tcp)
    cell.set_dynamic_mesh(box.vertices, box.faces)
    try:
        assert cell.check(OVER_FIELD).cls == "dynamic"
    finally:
        cell.clear_dynamic()


def test_without_payload_the_gripper_alone_is_checked() -> None:
    bare = Cell()
    try:
        q = np.array(OVER_FIELD)
        q[2] += 0.04  # lower the TCP a bit: the block would touch the table, the open fingers not yet
        held = Cell(payload=BLOCK)
        try:
            assert held.check(q).cls == "static"
        finally:
            held.close()
        assert bare.check(q).cls == "none"
    finally:
        bare.close()


def test_dynamic_boxes_are_moved_not_rebuilt(cell: Cell) -> None:
    tcp = cell.tcp_pose(OVER_FIELD)[:3, 3]
    far = np.array([[-1.2, 0.6, 0.04, 0, 0, 0, 1]])
    cell.set_dynamic_boxes([BLOCK], far)
    first = cell._dynamic[0]
    assert cell.check(OVER_FIELD).cls == "none"
    cell.set_dynamic_boxes([BLOCK, BLOCK], np.array([[*tcp, 0, 0, 0, 1], far[0]]))
    try:
        assert cell._dynamic[0] == first and cell.dynamic_count == 2
        assert cell.check(OVER_FIELD).hits == ("dynamic:0",)
        cell.set_dynamic_boxes([(0.3, 0.3, 0.3)], far)  # another size: a new body, the old ones gone
        assert cell.dynamic_count == 1 and cell.check(OVER_FIELD).cls == "none"
    finally:
        cell.clear_dynamic()
