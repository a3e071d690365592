"""The UR10 model: URDF forward kinematics against the DH equations, the gripper and the payload link."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from simulation.sim.ur10 import (
    DH_A,
    DH_ALPHA,
    DH_D,
    TCP_OFFSET,
    UR10Spec,
    dh_fk,
    link_frames,
    load,
    solve_ik,
    urdf_path,
    urdf_text,
)


@pytest.fixture()
def robot():
    c = p.connect(p.DIRECT)
    body = load(c, UR10Spec(payload=(0.12, 0.12, 0.08)))
    count = p.getNumJoints(body, physicsClientId=c)
    names = {p.getJointInfo(body, j, physicsClientId=c)[12].decode(): j for j in range(count)}
    yield c, body, names
    p.disconnect(physicsClientId=c)


def _dh_by_hand(q: np.ndarray) -> np.ndarray:
    """The chain written out term by term (independent of ``dh_transform``)."""
    t = np.eye(4)
    for i in range(6):
        rz = np.eye(4)
        rz[:2, :2] = [[math.cos(q[i]), -math.sin(q[i])], [math.sin(q[i]), math.cos(q[i])]]
        tz = np.eye(4)
        tz[2, 3] = DH_D[i]
        tx = np.eye(4)
        tx[0, 3] = DH_A[i]
        rx = np.eye(4)
        rx[1:3, 1:3] = [[math.cos(DH_ALPHA[i]), -math.sin(DH_ALPHA[i])], [math.sin(DH_ALPHA[i]), math.cos(DH_ALPHA[i])]]
        t = t @ rz @ tz @ tx @ rx
    return t


def test_published_dh_values() -> None:
    assert DH_D == (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)
    assert DH_A == (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)
    assert np.allclose(DH_ALPHA, (math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0))


def test_zero_pose_matches_closed_form() -> None:
    # at q = 0 the UR flange sits at (a2 + a3, -(d4 + d6), d1 - d5) and points along -y
    t = dh_fk(np.zeros(6))
    assert np.allclose(t[:3, 3], (-0.612 - 0.5723, -(0.163941 + 0.0922), 0.1273 - 0.1157), atol=1e-9)
    assert np.allclose(t[:3, 2], (0, -1, 0), atol=1e-9)


def test_urdf_fk_matches_dh(robot) -> None:
    c, body, names = robot
    rng = np.random.default_rng(7)
    for _ in range(100):
        q = rng.uniform(-math.pi, math.pi, 6)
        for j in range(6):
            p.resetJointState(body, j, q[j], physicsClientId=c)
        for link, offset in (("tool0", 0.0), ("tcp", TCP_OFFSET), ("payload", TCP_OFFSET)):
            state = p.getLinkState(body, names[link], computeForwardKinematics=True, physicsClientId=c)
            expected = _dh_by_hand(q)
            expected = expected @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, offset], [0, 0, 0, 1.0]])
            assert np.allclose(state[4], expected[:3, 3], atol=1e-5)
            rot = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
            assert np.allclose(rot, expected[:3, :3], atol=1e-5)
        assert np.allclose(dh_fk(q, tcp_offset=TCP_OFFSET), _dh_by_hand(q) @ np.diag([1, 1, 1, 1.0])
                           @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, TCP_OFFSET], [0, 0, 0, 1.0]]))


def test_gripper_fingers_span_the_stroke(robot) -> None:
    c, body, names = robot
    count = p.getNumJoints(body, physicsClientId=c)
    joints = {p.getJointInfo(body, j, physicsClientId=c)[1].decode(): j for j in range(count)}
    for j in (joints["finger_left_joint"], joints["finger_right_joint"]):
        info = p.getJointInfo(body, j, physicsClientId=c)
        assert info[2] == p.JOINT_PRISMATIC
        assert info[8] == 0.0 and info[9] == pytest.approx(0.07)  # 2F-140: 140 mm stroke
    for j in range(6):
        p.resetJointState(body, j, 0.0, physicsClientId=c)
    for j in (joints["finger_left_joint"], joints["finger_right_joint"]):
        p.resetJointState(body, j, 0.07, physicsClientId=c)
    left = p.getAABB(body, names["finger_left"], physicsClientId=c)
    right = p.getAABB(body, names["finger_right"], physicsClientId=c)
    gap = max(left[0][k] - right[1][k] for k in range(3))
    assert gap == pytest.approx(0.14, abs=2e-3) or max(right[0][k] - left[1][k] for k in range(3)) == pytest.approx(
        0.14, abs=2e-3)


def test_urdf_is_cached_by_content(tmp_path) -> None:
    a = urdf_path(UR10Spec(), tmp_path)
    b = urdf_path(UR10Spec(), tmp_path)
    c = urdf_path(UR10Spec(payload=(0.1, 0.1, 0.1)), tmp_path)
    assert a == b != c
    assert "payload" not in urdf_text(UR10Spec()) and "payload" in c.read_text()


def test_ik_round_trip() -> None:
    q = np.array([0.3, -1.1, 1.4, -1.8, -1.5, 0.2])
    t = dh_fk(q, tcp_offset=TCP_OFFSET)
    sol, residual = solve_ik(t[:3, 3], t[:3, :3], q + 0.1)
    assert residual < 1e-6
    assert np.allclose(dh_fk(sol, tcp_offset=TCP_OFFSET), t, atol=1e-6)


def test_static_arm_bodies_match_the_urdf() -> None:
    from simulation.sim.arm_bodies import ArmBodies

    c = p.connect(p.DIRECT)
    try:
        urdf = load(c, UR10Spec())
        count = p.getNumJoints(urdf, physicsClientId=c)
        joints = {p.getJointInfo(urdf, j, physicsClientId=c)[1].decode(): j for j in range(count)}
        arm = ArmBodies(c)
        probe = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_SPHERE, radius=0.01, physicsClientId=c),
                                  physicsClientId=c)
        rng = np.random.default_rng(4)
        for _ in range(10):
            q, grip = rng.uniform(-math.pi, math.pi, 6), rng.uniform(0, 0.07)
            for j in range(6):
                p.resetJointState(urdf, j, q[j], physicsClientId=c)
            for name in ("finger_left_joint", "finger_right_joint"):
                p.resetJointState(urdf, joints[name], grip, physicsClientId=c)
            arm.set_pose(q, grip)
            tcp = dh_fk(q, tcp_offset=TCP_OFFSET)[:3, 3]
            for k in range(12):
                centre = (tcp if k < 8 else np.zeros(3)) + rng.normal(0, 0.2 if k < 8 else 0.6, 3)
                p.resetBasePositionAndOrientation(probe, centre.tolist(), (0, 0, 0, 1), physicsClientId=c)
                d_urdf = min(pt[8] for pt in p.getClosestPoints(urdf, probe, 3.0, physicsClientId=c))
                d_arm = min(pt[8] for body in arm.ids for pt in p.getClosestPoints(body, probe, 3.0, physicsClientId=c))
                assert d_urdf == pytest.approx(d_arm, abs=1e-5)
    finally:
        p.disconnect(physicsClientId=c)


def test_link_frames_match_pybullet(robot) -> None:
    c, body, names = robot
    count = p.getNumJoints(body, physicsClientId=c)
    joints = {p.getJointInfo(body, j, physicsClientId=c)[1].decode(): j for j in range(count)}
    rng = np.random.default_rng(5)
    for _ in range(20):
        q, grip = rng.uniform(-math.pi, math.pi, 6), rng.uniform(0, 0.07)
        for j in range(6):
            p.resetJointState(body, j, q[j], physicsClientId=c)
        for name in ("finger_left_joint", "finger_right_joint"):
            p.resetJointState(body, joints[name], grip, physicsClientId=c)
        for link, t in link_frames(q, grip).items():
            if link == "base_link":
                pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=c)
            else:
                state = p.getLinkState(body, names[link], computeForwardKinematics=True, physicsClientId=c)
                pos, quat = state[4], state[5]
            assert np.allclose(pos, t[:3, 3], atol=1e-5), link
            assert np.allclose(np.asarray(p.getMatrixFromQuaternion(quat)).reshape(3, 3), t[:3, :3], atol=1e-5), link


def test_quat_from_matrix_matches_scipy() -> None:
    from scipy.spatial.transform import Rotation

    from simulation.sim.ur10 import quat_from_matrix

    for r in Rotation.random(200, random_state=1):
        q = quat_from_matrix(r.as_matrix())
        ref = r.as_quat()
        assert np.allclose(q, ref if ref[3] >= 0 else -ref, atol=1e-9)
    for m in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])):
        assert np.allclose(Rotation.from_quat(quat_from_matrix(m)).as_matrix(), m, atol=1e-12)
