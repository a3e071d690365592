"""Closed-form inverse kinematics of the UR10 (standard DH, as :mod:`simulation.sim.ur10`): up to 8 solutions.

The derivation is the usual one for a UR arm (three parallel axes 2-4, a spherical-like wrist offset by ``d4``,
``d5``, ``d6``): shoulder (theta1, 2 branches) from the wrist centre, wrist 2 (theta5, 2 branches) from the
flange position, wrist 3 (theta6) from the flange orientation, then a planar 2-link problem for theta2 and theta3
(elbow up/down) and theta4 by subtraction. Every solution is checked by forward kinematics before it is returned,
so a degenerate branch (wrist singularity, out of reach) simply drops out.

Measured: about 0.1 ms for all 8 solutions with numpy (the numerical ``ur10.solve_ik`` needs scipy and ~5 ms).
The printing scene's pose action (:mod:`simulation.worker.scenes.printing`) uses it; tests compare it with
``dh_fk`` over random joint vectors.
"""

from __future__ import annotations

import math

import numpy as np

from simulation.sim.ur10 import DH_A, DH_ALPHA, DH_D, Joints, dh_fk, dh_transform

#: a solution counts when forward kinematics lands this close (m, and Frobenius norm of the rotation error)
IK_TOLERANCE = 1e-6


def _t(i: int, theta: float) -> np.ndarray:
    return dh_transform(DH_A[i], DH_D[i], DH_ALPHA[i], theta)


def _inv(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform ``t : (4, 4)`` (transpose; 10 times cheaper than ``np.linalg.inv``)."""
    out = np.eye(4)
    r = t[:3, :3].T
    out[:3, :3] = r
    out[:3, 3] = -r @ t[:3, 3]
    return out


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def ik_all(flange: np.ndarray, *, verify: bool = True) -> np.ndarray:
    """``solutions : (k, 6)`` joint vectors (each angle in (-pi, pi]) whose flange pose is ``flange : (4, 4)``;
    k is 0 (out of reach) to 8. ``verify=False`` skips the forward-kinematics check of each branch (the caller
    checks the one it picks: :func:`ik_nearest`)."""
    d4, d6 = DH_D[3], DH_D[5]
    a2, a3 = DH_A[1], DH_A[2]
    t06 = np.asarray(flange, dtype=np.float64)
    p05 = t06 @ np.array([0.0, 0.0, -d6, 1.0])
    r = math.hypot(p05[0], p05[1])
    if r < abs(d4) + 1e-12:
        return np.zeros((0, 6))
    psi = math.atan2(p05[1], p05[0])
    phi = math.acos(max(-1.0, min(1.0, d4 / r)))
    t60 = _inv(t06)
    out: list[list[float]] = []
    for s1 in (1.0, -1.0):
        q1 = psi + s1 * phi + math.pi / 2
        c1, sn1 = math.cos(q1), math.sin(q1)
        arg5 = (t06[0, 3] * sn1 - t06[1, 3] * c1 - d4) / d6
        if abs(arg5) > 1.0 + 1e-9:
            continue
        for s5 in (1.0, -1.0):
            q5 = s5 * math.acos(max(-1.0, min(1.0, arg5)))
            sn5 = math.sin(q5)
            if abs(sn5) < 1e-9:
                q6 = 0.0  # wrist singularity: q4 and q6 share one axis; any split is a solution
            else:
                q6 = math.atan2((-t60[1, 0] * sn1 + t60[1, 1] * c1) / sn5, (t60[0, 0] * sn1 - t60[0, 1] * c1) / sn5)
            t01 = _t(0, q1)
            t45, t56 = _t(4, q5), _t(5, q6)
            t14 = _inv(t01) @ t06 @ _inv(t45 @ t56)
            px, py = t14[0, 3], t14[1, 3]  # axes 2-4 are parallel to z1: the arm moves in frame 1's x-y plane
            rho2 = px * px + py * py
            arg3 = (rho2 - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(arg3) > 1.0 + 1e-9:
                continue
            for s3 in (1.0, -1.0):
                q3 = s3 * math.acos(max(-1.0, min(1.0, arg3)))
                q2 = math.atan2(py, px) - math.atan2(a3 * math.sin(q3), a2 + a3 * math.cos(q3))
                t34 = _inv(_t(2, q3)) @ _inv(_t(1, q2)) @ t14
                q4 = math.atan2(t34[1, 0], t34[0, 0])
                out.append([_wrap(v) for v in (q1, q2, q3, q4, q5, q6)])
    good = [q for q in out if _error(q, t06) < IK_TOLERANCE] if verify else out
    return np.asarray(good, dtype=np.float64).reshape(-1, 6)


def _error(q: Joints, target: np.ndarray) -> float:
    t = dh_fk(q)
    return float(np.linalg.norm(t[:3, 3] - target[:3, 3]) + np.linalg.norm(t[:3, :3] - target[:3, :3]))


def ik_ranked(tcp: np.ndarray, tcp_offset: float, reference: Joints, lower: Joints | None = None,
              upper: Joints | None = None, *, first: bool = False) -> list[np.ndarray]:
    """Every solution ``(6,)`` for the TCP pose ``tcp : (4, 4)`` (``tcp_offset`` m beyond the flange along its z)
    that lies within ``[lower, upper]`` (each angle turned by a multiple of 2 pi, the same pose, to lie within the
    limits and nearest its reference) and really lands on the pose, nearest to ``reference : (6,)`` first.
    ``first``: only the nearest (the others are not verified)."""
    flange = np.asarray(tcp, dtype=np.float64) @ np.array(
        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -tcp_offset], [0, 0, 0, 1.0]])
    ref = np.asarray(reference, dtype=np.float64)
    lo = np.full(6, -math.inf) if lower is None else np.asarray(lower, dtype=np.float64)
    hi = np.full(6, math.inf) if upper is None else np.asarray(upper, dtype=np.float64)
    shifts = np.array([-2 * math.pi, 0.0, 2 * math.pi])
    ranked: list[tuple[float, np.ndarray]] = []
    for q in ik_all(flange, verify=False):
        options = q[:, None] + shifts[None, :]  # (6, 3): each joint turned by -2 pi, 0, +2 pi
        allowed = (options >= lo[:, None] - 1e-12) & (options <= hi[:, None] + 1e-12)
        if not np.all(allowed.any(axis=1)):
            continue
        cost = np.where(allowed, (options - ref[:, None]) ** 2, math.inf)
        pick = np.argmin(cost, axis=1)
        ranked.append((float(cost[np.arange(6), pick].sum()), options[np.arange(6), pick]))
    out = []
    for _, q in sorted(ranked, key=lambda item: item[0]):
        if _error(q, flange) < IK_TOLERANCE:
            out.append(q)
            if first:
                break
    return out


def ik_nearest(tcp: np.ndarray, tcp_offset: float, reference: Joints, lower: Joints | None = None,
               upper: Joints | None = None) -> np.ndarray | None:
    """The solution of :func:`ik_ranked` nearest to ``reference``; None when no solution lies within the limits."""
    ranked = ik_ranked(tcp, tcp_offset, reference, lower, upper, first=True)
    return ranked[0] if ranked else None
