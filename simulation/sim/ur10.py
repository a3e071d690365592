"""A UR10 written from its published DH parameters, with a Robotiq 2F-140 sized gripper and a TCP frame.

pybullet_data ships no UR robot, so :func:`urdf_text` writes a URDF whose link frames follow the standard DH
convention ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``: joint ``i`` turns about the z axis of DH frame
``i-1`` and the fixed part of ``T_i`` is the origin of joint ``i+1``. :func:`dh_fk` computes the same chain
from the equations alone; the tests compare the two.

Collision shapes are simple: capsules for the arm tubes, cylinders for the joint housings (offsets of the
real arm along the joint-2 axis taken from the UR10's published link lengths), boxes for the gripper. An
optional box ``payload`` held at the TCP (a block, a print candidate) becomes a fixed link, so that a
collision check of "the pose holding a block" is one check of one body.

Frames: ``tool0`` is DH frame 6 (the flange; z out of the flange), ``tcp`` lies ``TCP_OFFSET`` further
along that z, between the finger pads. Angles in radians, lengths in metres.
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

#: standard DH parameters of the UR10 (a, d, alpha) per joint
DH_A = (0.0, -0.612, -0.5723, 0.0, 0.0, 0.0)
DH_D = (0.1273, 0.0, 0.0, 0.163941, 0.1157, 0.0922)
DH_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

#: the real arm's offsets along the joint-2 axis (UR10 link lengths): upper arm and forearm tube
SHOULDER_OFFSET = 0.220941
ELBOW_OFFSET = -0.1719

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
ARM_LINKS = ("shoulder", "upper_arm", "forearm", "wrist_1_link", "wrist_2_link", "wrist_3_link")
JOINT_LIMIT = 2 * math.pi

#: Robotiq 2F-140 like gripper: body on the flange, two prismatic fingers (stroke 0..140 mm)
GRIPPER_BODY = (0.16, 0.075, 0.13)  # x (finger direction), y, z (along the flange axis)
FINGER_SIZE = (0.02, 0.035, 0.11)  # thickness, width, length
GRIPPER_STROKE = 0.14
#: TCP: between the finger pads, this far from the flange (the pads span z 0.13..0.24)
TCP_OFFSET = 0.20

#: the print head of case B (a pellet/filament extruder on the flange) and its nozzle: the TCP is the nozzle tip,
#: TCP z = the nozzle's direction. The nozzle is longer than half a 90 mm segment, so the head stays above the
#: candidate it prints.
PRINT_HEAD_BODY = (0.11, 0.11, 0.15)  # x, y, z (along the flange axis)
NOZZLE_RADIUS = 0.012
NOZZLE_LENGTH = 0.08
NOZZLE_TCP_OFFSET = PRINT_HEAD_BODY[2] + NOZZLE_LENGTH
#: the nozzle's tip: a cone from a flat annulus of this radius around the orifice, widening at this half-angle to
#: the nozzle's radius. At 45 deg a nozzle tilted by the printability limit (45 deg) lays its cone flat along the
#: layer plane, as a real nozzle's tip does; a flat-bottomed 24 mm cylinder would dig its rim into any support
NOZZLE_TIP_RADIUS = 0.0015
NOZZLE_CONE_DEG = 45.0
NOZZLE_CONE_LENGTH = (NOZZLE_RADIUS - NOZZLE_TIP_RADIUS) / math.tan(math.radians(NOZZLE_CONE_DEG))
#: the tools the cell can carry
TOOLS = ("gripper", "nozzle")


def tcp_offset_of(tool: str) -> float:
    """Flange-to-TCP distance (m) along the flange z of ``tool`` (one of :data:`TOOLS`)."""
    if tool not in TOOLS:
        raise ValueError(f"expected a tool in {TOOLS}, got {tool!r}")
    return TCP_OFFSET if tool == "gripper" else NOZZLE_TCP_OFFSET

LINK_MASSES = (7.1, 12.7, 4.27, 2.0, 2.0, 0.365)

#: a joint vector ``(6,)``: a sequence or an array
Joints = Sequence[float] | np.ndarray


def dh_transform(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    """Return the ``(4, 4)`` standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` (pybullet's order, ``w >= 0``) of a rotation matrix ``r : (3, 3)``.

    Shepperd's method in plain floats: about 50 times faster than scipy per call, which matters for the
    dozen link poses set per action."""
    m00, m01, m02 = float(r[0, 0]), float(r[0, 1]), float(r[0, 2])
    m10, m11, m12 = float(r[1, 0]), float(r[1, 1]), float(r[1, 2])
    m20, m21, m22 = float(r[2, 0]), float(r[2, 1]), float(r[2, 2])
    tr = m00 + m11 + m22
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    out = np.array(q)
    out /= np.linalg.norm(out)
    return -out if out[3] < 0 else out


def dh_fk(q: Joints, *, tcp_offset: float = 0.0) -> np.ndarray:
    """Forward kinematics from the DH equations: ``(4, 4)`` pose of the flange (or TCP) in the base frame."""
    if len(q) != 6:
        raise ValueError(f"expected 6 joint angles, got {len(q)}")
    t = np.eye(4)
    for i in range(6):
        t = t @ dh_transform(DH_A[i], DH_D[i], DH_ALPHA[i], float(q[i]))
    if tcp_offset:
        t = t @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, tcp_offset], [0, 0, 0, 1.0]])
    return t


@dataclass(frozen=True)
class UR10Spec:
    """What goes into the URDF. ``payload`` is the full size (x, y, z) of a box held at the TCP, or None."""

    payload: tuple[float, float, float] | None = None
    #: give links zero mass (a kinematic obstacle: for collision worlds)
    massless: bool = False
    #: the gripper of case A or the print head of case B (:data:`TOOLS`)
    tool: str = "gripper"


def _rpy_for_z(direction: Sequence[float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw turning +z onto ``direction`` (for capsules, which pybullet builds along z)."""
    x, y, z = (float(c) for c in direction)
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    # Rz(yaw) Ry(pitch) maps z to (cos yaw sin pitch, sin yaw sin pitch, cos pitch)
    return 0.0, math.acos(max(-1.0, min(1.0, z))), math.atan2(y, x)


def _f(v: Sequence[float]) -> str:
    return " ".join(f"{float(c):.9g}" for c in v)


@dataclass(frozen=True)
class Shape:
    """One collision shape of a link, in the link frame. ``kind`` box: ``size`` = full extents (3);
    cylinder / capsule (along the shape's z): ``size`` = (radius, length); mesh: ``file`` an OBJ whose convex hull
    is the shape (``size`` its bounding extents, for reference)."""

    kind: str
    center: tuple[float, ...]
    rpy: tuple[float, ...]
    size: tuple[float, ...]
    file: str = ""

    def xml(self, tag: str) -> str:
        if self.kind == "box":
            geometry = f'<box size="{_f(self.size)}"/>'
        elif self.kind == "mesh":
            geometry = f'<mesh filename="{self.file}"/>'
        else:
            geometry = f'<{self.kind} radius="{self.size[0]:.9g}" length="{self.size[1]:.9g}"/>'
        return f'<{tag}><origin xyz="{_f(self.center)}" rpy="{_f(self.rpy)}"/><geometry>{geometry}</geometry></{tag}>'


def _capsule(p0: Sequence[float], p1: Sequence[float], radius: float) -> list[Shape]:
    mid = tuple((a + b) / 2 for a, b in zip(p0, p1, strict=True))
    d = [b - a for a, b in zip(p0, p1, strict=True)]
    return [Shape("capsule", mid, _rpy_for_z(d), (radius, math.sqrt(sum(c * c for c in d))))]


def _cylinder(center: Sequence[float], axis: Sequence[float], length: float, radius: float) -> list[Shape]:
    return [Shape("cylinder", tuple(center), _rpy_for_z(axis), (radius, length))]


def _box(center: Sequence[float], size: Sequence[float]) -> list[Shape]:
    return [Shape("box", tuple(center), (0.0, 0.0, 0.0), tuple(size))]


def _link(name: str, shapes: list[Shape], mass: float, rgba: str = "0.7 0.72 0.75 1") -> str:
    inertia = max(mass, 1e-3) * 0.01
    material = f'<material name="m_{name}"><color rgba="{rgba}"/></material>'  # one per link: pybullet shares by name
    visuals = "".join(sh.xml("visual").replace("</visual>", material + "</visual>") for sh in shapes)
    return (
        f'<link name="{name}"><inertial><mass value="{mass}"/>'
        f'<inertia ixx="{inertia}" iyy="{inertia}" izz="{inertia}" ixy="0" ixz="0" iyz="0"/></inertial>'
        f"{visuals}{''.join(sh.xml('collision') for sh in shapes)}</link>"
    )


def _joint(name: str, kind: str, parent: str, child: str, xyz: Sequence[float], rpy: Sequence[float],
           axis: Sequence[float] = (0, 0, 1), lower: float = 0.0, upper: float = 0.0) -> str:
    limit = f'<limit lower="{lower}" upper="{upper}" effort="330" velocity="2.1"/>' if kind != "fixed" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/><axis xyz="{_f(axis)}"/>{limit}</joint>'
    )


def arm_shapes() -> dict[str, list[Shape]]:
    """The collision shapes of the base and the six arm links, each in its link frame."""
    s, e = SHOULDER_OFFSET, SHOULDER_OFFSET + ELBOW_OFFSET
    return {
        "base_link": _cylinder((0, 0, 0.03), (0, 0, 1), 0.06, 0.09),
        # link1: DH frame 0 turned by q1; the joint-2 axis is -y here
        "shoulder": _cylinder((0, 0, 0.09), (0, 0, 1), 0.12, 0.078)
        + _cylinder((0, -0.07, DH_D[0]), (0, 1, 0), 0.14, 0.078),
        # link2: DH frame 1 turned by q2 (z = joint-2 axis); the tube runs along -x at the shoulder offset
        "upper_arm": _cylinder((0, 0, s * 0.5 + 0.03), (0, 0, 1), s - 0.06, 0.078)
        + _capsule((-0.06, 0, s), (DH_A[1] + 0.06, 0, s), 0.06),
        "forearm": _cylinder((0, 0, (e + s) / 2), (0, 0, 1), s - e + 0.1, 0.064)
        + _capsule((-0.06, 0, e), (DH_A[2] + 0.05, 0, e), 0.05),
        "wrist_1_link": _cylinder((0, 0, (e + DH_D[3]) / 2 + 0.01), (0, 0, 1), DH_D[3] - e + 0.06, 0.048),
        "wrist_2_link": _cylinder((0, 0, DH_D[4] / 2 - 0.005), (0, 0, 1), DH_D[4] + 0.05, 0.047),
        "wrist_3_link": _cylinder((0, 0, DH_D[5] / 2 - 0.01), (0, 0, 1), DH_D[5] - 0.02, 0.046),
    }


def tool_shapes(payload: tuple[float, float, float] | None = None, tool: str = "gripper") -> dict[str, list[Shape]]:
    """Gripper body (in the flange frame ``tool0``), one finger each (in its own frame, the inner face at
    x = 0) and the payload (in the TCP frame); for the ``nozzle`` tool the print head and the nozzle (both in the
    flange frame)."""
    tcp_offset_of(tool)
    if tool == "nozzle":
        hz = PRINT_HEAD_BODY[2]
        body = NOZZLE_LENGTH - NOZZLE_CONE_LENGTH
        nozzle = _cylinder((0, 0, hz + body / 2), (0, 0, 1), body, NOZZLE_RADIUS)
        tip = Shape("mesh", (0.0, 0.0, hz + body + NOZZLE_CONE_LENGTH / 2), (0.0, 0.0, 0.0),
                    (2 * NOZZLE_RADIUS, 2 * NOZZLE_RADIUS, NOZZLE_CONE_LENGTH), str(nozzle_tip_obj()))
        return {"print_head": _box((0, 0, hz / 2), PRINT_HEAD_BODY), "nozzle": [*nozzle, tip]}
    fx, fz = FINGER_SIZE[0], FINGER_SIZE[2]
    out = {
        "gripper_body": _box((0, 0, GRIPPER_BODY[2] / 2), GRIPPER_BODY),
        "finger_left": _box((fx / 2, 0, fz / 2), FINGER_SIZE),
        "finger_right": _box((-fx / 2, 0, fz / 2), FINGER_SIZE),
    }
    if payload is not None:
        out["payload"] = _box((0, 0, 0), payload)
    return out


def urdf_text(spec: UR10Spec = UR10Spec()) -> str:
    """The URDF of the arm, gripper, TCP frame and optional payload, as a string."""
    m = [0.0] * 6 if spec.massless else list(LINK_MASSES)
    shapes = arm_shapes()
    tools = tool_shapes(spec.payload, spec.tool)
    parts = ['<?xml version="1.0"?>', f'<robot name="ur10_{"2f140" if spec.tool == "gripper" else spec.tool}">']
    parts.append(_link("base_link", shapes["base_link"], 4.0, "0.3 0.3 0.32 1"))
    parent = "base_link"
    for i in range(6):
        child = ARM_LINKS[i]
        parts.append(_link(child, shapes[child], m[i]))
        # joint i+1 turns about z of DH frame i; its origin is the fixed part of T_i
        xyz, rpy = ((0, 0, 0), (0, 0, 0)) if i == 0 else ((DH_A[i - 1], 0, DH_D[i - 1]), (DH_ALPHA[i - 1], 0, 0))
        parts.append(_joint(ARM_JOINTS[i], "revolute", parent, child, xyz, rpy,
                            lower=-JOINT_LIMIT, upper=JOINT_LIMIT))
        parent = child
    gz = GRIPPER_BODY[2]
    gm = 0.0 if spec.massless else 1.0
    parts.append(_link("tool0", [], 0.0))
    parts.append(_joint("flange", "fixed", parent, "tool0", (DH_A[5], 0, DH_D[5]), (DH_ALPHA[5], 0, 0)))
    if spec.tool == "nozzle":
        parts.append(_link("print_head", tools["print_head"], gm * 2.0, "0.2 0.25 0.3 1"))
        parts.append(_joint("head_mount", "fixed", "tool0", "print_head", (0, 0, 0), (0, 0, 0)))
        parts.append(_link("nozzle", tools["nozzle"], gm * 0.1, "0.8 0.55 0.2 1"))
        parts.append(_joint("nozzle_mount", "fixed", "print_head", "nozzle", (0, 0, 0), (0, 0, 0)))
        parts.append(_link("tcp", [], 0.0))
        parts.append(_joint("tcp_joint", "fixed", "tool0", "tcp", (0, 0, NOZZLE_TCP_OFFSET), (0, 0, 0)))
        parts.append("</robot>")
        return "\n".join(parts)
    parts.append(_link("gripper_body", tools["gripper_body"], gm * 1.5, "0.15 0.15 0.17 1"))
    parts.append(_joint("gripper_mount", "fixed", "tool0", "gripper_body", (0, 0, 0), (0, 0, 0)))
    finger_parent, finger_xyz = "gripper_body", (0.0, 0.0, gz)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        name = f"finger_{side}"
        parts.append(_link(name, tools[name], gm * 0.1, "0.2 0.2 0.22 1"))
        parts.append(_joint(f"{name}_joint", "prismatic", finger_parent, name, finger_xyz, (0, 0, 0),
                            axis=(sign, 0, 0), lower=0.0, upper=GRIPPER_STROKE / 2))
    parts.append(_link("tcp", [], 0.0))
    parts.append(_joint("tcp_joint", "fixed", "tool0", "tcp", (0, 0, TCP_OFFSET), (0, 0, 0)))
    if "payload" in tools:
        parts.append(_link("payload", tools["payload"], 0.0 if spec.massless else 0.2, "0.85 0.6 0.35 1"))
        parts.append(_joint("payload_joint", "fixed", "tcp", "payload", (0, 0, 0), (0, 0, 0)))
    parts.append("</robot>")
    return "\n".join(parts)


def link_frames(q: Joints, grip: float = 0.0, tool: str = "gripper") -> dict[str, np.ndarray]:
    """``(4, 4)`` world poses of the link frames of :func:`urdf_text` (``base_link``, the arm links,
    ``tool0``, ``gripper_body``, the fingers at half-opening ``grip``, ``tcp``; or ``print_head``, ``nozzle`` and
    ``tcp`` of the nozzle tool), from the DH chain."""
    out = {"base_link": np.eye(4)}
    t = np.eye(4)
    for i in range(6):
        frame = t @ dh_transform(0.0, 0.0, 0.0, float(q[i]))
        out[ARM_LINKS[i]] = frame
        t = t @ dh_transform(DH_A[i], DH_D[i], DH_ALPHA[i], float(q[i]))
    if tool == "nozzle":
        out["tool0"] = out["print_head"] = out["nozzle"] = t
        tcp = np.eye(4)
        tcp[2, 3] = NOZZLE_TCP_OFFSET
        out["tcp"] = t @ tcp
        return out
    out["tool0"] = out["gripper_body"] = t
    for name, sign in (("finger_left", 1.0), ("finger_right", -1.0)):
        shift = np.eye(4)
        shift[:3, 3] = (sign * grip, 0.0, GRIPPER_BODY[2])
        out[name] = t @ shift
    tcp = np.eye(4)
    tcp[2, 3] = TCP_OFFSET
    out["tcp"] = t @ tcp
    return out


def cone_vertices(tip_radius: float, base_radius: float, length: float, sides: int = 24) -> np.ndarray:
    """The vertices ``(2 * sides, 3)`` of a truncated cone along z, centred: the tip ring (``tip_radius``) at
    ``z = +length / 2``, the base ring at ``-length / 2``; its convex hull is the solid."""
    a = np.linspace(0.0, 2 * math.pi, sides, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    tip = np.column_stack([tip_radius * ring, np.full(sides, length / 2)])
    base = np.column_stack([base_radius * ring, np.full(sides, -length / 2)])
    return np.vstack([tip, base])


def nozzle_tip_obj(directory: Path | None = None) -> Path:
    """An OBJ of the nozzle's tip cone (:data:`NOZZLE_TIP_RADIUS` .. :data:`NOZZLE_RADIUS` over
    :data:`NOZZLE_CONE_LENGTH`), written once into ``directory`` (default: the URDF cache)."""
    v = cone_vertices(NOZZLE_TIP_RADIUS, NOZZLE_RADIUS, NOZZLE_CONE_LENGTH)
    n = len(v) // 2
    faces: list[tuple[int, ...]] = [(i + 1, (i + 1) % n + 1, (i + 1) % n + 1 + n) for i in range(n)]
    faces += [(i + 1, (i + 1) % n + 1 + n, i + 1 + n) for i in range(n)]
    faces += [tuple(range(n, 0, -1)), tuple(range(n + 1, 2 * n + 1))]
    text = "".join(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in v)
    text += "".join("f " + " ".join(str(k) for k in face) + "\n" for face in faces)
    return _cached(text, "nozzle_tip", ".obj", directory)


def urdf_path(spec: UR10Spec = UR10Spec(), directory: Path | None = None) -> Path:
    """Write the URDF (once per distinct spec) into ``directory`` (default: a temp cache) and return its path."""
    return _cached(urdf_text(spec), "ur10", ".urdf", directory)


def _cached(text: str, stem: str, suffix: str, directory: Path | None) -> Path:
    """``text`` written once, atomically, as ``<stem>_<digest><suffix>`` into ``directory`` (default: a temp
    cache shared by the processes of this machine); its path."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    folder = directory or Path(tempfile.gettempdir()) / "deepbuilder-urdf"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{stem}_{digest}{suffix}"
    if not path.exists():
        tmp = path.with_suffix(f".{digest}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return path


def load(client: int, spec: UR10Spec = UR10Spec(), *, self_collision: bool = False) -> int:
    """Load the URDF into pybullet with a fixed base and true cylinders (pybullet otherwise meshes them)."""
    flags = p.URDF_USE_IMPLICIT_CYLINDER | (p.URDF_USE_SELF_COLLISION if self_collision else 0)
    return int(p.loadURDF(str(urdf_path(spec)), useFixedBase=True, flags=flags, physicsClientId=client))


def solve_ik(
    position: Joints,
    rotation: np.ndarray,
    q0: Joints,
    *,
    tcp_offset: float = TCP_OFFSET,
    lower: Joints | None = None,
    upper: Joints | None = None,
) -> tuple[np.ndarray, float]:
    """Numerical IK from ``q0``: joints whose TCP reaches ``position : (3,)`` with ``rotation : (3, 3)``.

    Returns ``(q : (6,), residual)`` where residual is the position error (m) plus the rotation error
    (Frobenius norm). For tests, tools and scripted moves; the agent acts in joint space."""
    from scipy.optimize import least_squares

    target_p = np.asarray(position, dtype=float)
    target_r = np.asarray(rotation, dtype=float)

    def err(q: np.ndarray) -> np.ndarray:
        t = dh_fk(q, tcp_offset=tcp_offset)
        return np.concatenate([t[:3, 3] - target_p, 0.3 * (t[:3, :3] - target_r).ravel()])

    lo = np.full(6, -JOINT_LIMIT) if lower is None else np.asarray(lower, dtype=float)
    hi = np.full(6, JOINT_LIMIT) if upper is None else np.asarray(upper, dtype=float)
    sol = least_squares(err, np.clip(np.asarray(q0, dtype=float), lo + 1e-9, hi - 1e-9), bounds=(lo, hi))
    t = dh_fk(sol.x, tcp_offset=tcp_offset)
    residual = float(np.linalg.norm(t[:3, 3] - target_p) + np.linalg.norm(t[:3, :3] - target_r))
    return sol.x, residual
