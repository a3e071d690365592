"""Pose actions: a normalised action -> a TCP pose over the play field (both cases' ``pose`` action mode).

Six values in [-1, 1] (callers clip): ``a[0:2]`` the TCP's x, y over the play field (``-1`` / ``+1`` its edges),
``a[2]`` its height over ``z_range``, ``a[3:5]`` the tool's lean (a vector on the unit disc: tilt = ``max_tilt *
min(1, |(a3, a4)|)`` towards the horizontal direction ``atan2(a4, a3)``), ``a[5]`` the yaw about the vertical
(``yaw_span`` per unit); ``a[2]`` may instead be read as a clearance over what lies under the held block
(:func:`held_box_extent`; case A's ``pose_height="structure"``). At zero lean the tool points straight down (TCP z =
-world z, TCP x = world x at zero yaw). The joints come from the closed-form IK
(:func:`simulation.sim.ur_ik.ik_nearest`): a pose no branch reaches within the joint limits is unreachable, which
the scenes answer as they answer an unreachable plan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: the tool straight down: TCP x along world x, TCP z along -world z
DOWN = np.diag([1.0, -1.0, -1.0])


def lean(tilt: float, azimuth: float) -> np.ndarray:
    """Rotation ``(3, 3)`` tilting a vertical axis by ``tilt`` rad towards the horizontal direction ``azimuth``."""
    axis = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
    c, s = math.cos(tilt), math.sin(tilt)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + s * k + (1 - c) * (k @ k)


@dataclass(frozen=True)
class PoseRange:
    """The poses an action spans: the field (centre, full size; m), the TCP height range (m), the largest lean and
    the yaw per unit of action (rad)."""

    field_center: tuple[float, float]
    field_size: tuple[float, float]
    z_range: tuple[float, float]
    max_tilt: float
    yaw_span: float

    def tcp(self, a: np.ndarray) -> np.ndarray:
        """The TCP pose ``(4, 4)`` of the first six values of a clipped action ``a : (>= 6,)``."""
        (fx, fy), (sx, sy) = self.field_center, self.field_size
        z0, z1 = self.z_range
        pos = np.array([fx + 0.5 * sx * a[0], fy + 0.5 * sy * a[1], z0 + 0.5 * (z1 - z0) * (a[2] + 1.0)])
        tilt = self.max_tilt * min(1.0, math.hypot(a[3], a[4]))
        yaw = float(a[5]) * self.yaw_span
        cy, sy_ = math.cos(yaw), math.sin(yaw)
        rz = np.array([[cy, -sy_, 0.0], [sy_, cy, 0.0], [0.0, 0.0, 1.0]])
        tcp = np.eye(4)
        tcp[:3, :3] = lean(tilt, math.atan2(a[4], a[3])) @ rz @ DOWN
        tcp[:3, 3] = pos
        return tcp

    def action_at(self, x: float, y: float, z: float) -> list[float]:
        """The six values whose TCP stands at ``(x, y, z)`` (m, base frame) pointing straight down."""
        (fx, fy), (sx, sy) = self.field_center, self.field_size
        z0, z1 = self.z_range
        return [(x - fx) / (sx / 2), (y - fy) / (sy / 2), 2 * (z - z0) / (z1 - z0) - 1, 0.0, 0.0, 0.0]


def held_box_extent(rotation: np.ndarray, size: tuple[float, float, float], samples: int = 5
                    ) -> tuple[np.ndarray, float]:
    """Where a box of ``size : (3,)`` (m) held centred at the TCP with ``rotation : (3, 3)`` reaches: ``xy :
    (samples**2, 2)``, points over its horizontal bounding rectangle relative to the TCP (corners and edges
    included), and the height of its lowest corner relative to the TCP (m, <= 0)."""
    corners = box_corners(rotation, size)
    lo, hi = corners[:, :2].min(axis=0), corners[:, :2].max(axis=0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], samples), np.linspace(lo[1], hi[1], samples), indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=-1), float(corners[:, 2].min())


def box_corners(rotation: np.ndarray, size: tuple[float, float, float]) -> np.ndarray:
    """The corners ``(8, 3)`` of a box of ``size : (3,)`` (m) centred at the origin and turned by ``rotation :
    (3, 3)``."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=np.float64)
    return (signs * (0.5 * np.asarray(size, dtype=np.float64))) @ np.asarray(rotation).T


def box_underside(rotation: np.ndarray, size: tuple[float, float, float], xy: np.ndarray) -> np.ndarray:
    """The height, relative to the box's centre, of the underside of a box of ``size : (3,)`` (m) turned by
    ``rotation : (3, 3)``, on the vertical lines through ``xy : (n, 2)`` (relative to the centre): ``(n,)``, NaN
    where a line misses the box. Lowering the box until it touches a surface ``s(xy)`` puts its centre at
    ``max(s - underside)``."""
    r = np.asarray(rotation, dtype=np.float64)
    half = 0.5 * np.asarray(size, dtype=np.float64)
    pts = np.zeros((len(xy), 3))
    pts[:, :2] = xy
    c = pts @ r  # the lines' points at z = 0 in the box's frame: (n, 3)
    d = r[2]  # the vertical in the box's frame: (3,)
    lo = np.full(len(xy), -np.inf)
    hi = np.full(len(xy), np.inf)
    for i in range(3):
        if abs(d[i]) < 1e-12:
            lo[np.abs(c[:, i]) > half[i]] = np.nan
            continue
        t0, t1 = (-half[i] - c[:, i]) / d[i], (half[i] - c[:, i]) / d[i]
        lo = np.maximum(lo, np.minimum(t0, t1))
        hi = np.minimum(hi, np.maximum(t0, t1))
    return np.where(lo <= hi + 1e-9, lo, np.nan)  # a line through an edge (round-off) still touches it
