"""The candidate segment of an action and the frames it lives in.

Frames (all 4x4 homogeneous, metres):

- TCP frame: the action pose; its z axis is the nozzle's direction (pointing down when printing upright).
- Candidate frame: the TCP frame rotated about its own z axis by the action's 7th value.
- Layer frame: the candidate frame turned upside down about its x axis (y and z negated), so that its
  z axis is the build direction (minus the nozzle direction) and layers are the planes z = const.
  The candidate is the axis-aligned cuboid ``[-size/2, size/2]`` in this frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import manifold3d as m3d
import numpy as np

from geometry_service.lib.mesh import box
from geometry_service.lib.tolerances import DEFAULT_SEGMENT_SIZE

_FLIP = np.diag([1.0, -1.0, -1.0])


def quat_to_matrix(q: np.ndarray | list[float]) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion ``q : (4,)`` given as x, y, z, w (normalised here)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Quaternion (4,) x, y, z, w of a rotation matrix ``r : (3, 3)``."""
    t = np.trace(r)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2
        q = [0.0, 0.0, 0.0, (r[k, j] - r[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (r[j, i] + r[i, j]) / s
        q[k] = (r[k, i] + r[i, k]) / s
    out = np.asarray(q)
    return out / np.linalg.norm(out)


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tilt_of(quaternion: np.ndarray | list[float]) -> float:
    """Angle (rad) between the TCP z axis (the nozzle) and the world's downward vertical."""
    z_axis = quat_to_matrix(quaternion)[:, 2]
    return float(math.acos(max(-1.0, min(1.0, -z_axis[2]))))


def invert(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform ``t : (4, 4)``."""
    out = np.eye(4)
    out[:3, :3] = t[:3, :3].T
    out[:3, 3] = -t[:3, :3].T @ t[:3, 3]
    return out


@dataclass(frozen=True)
class Candidate:
    """A cuboid segment at an action pose. ``layer_frame : (4, 4)`` maps layer to world coordinates."""

    position: np.ndarray  # (3,)
    quaternion: np.ndarray  # (4,) x, y, z, w of the TCP
    rotation: float  # rad about the TCP z axis
    size: np.ndarray  # (3,) x, y, z extents in the candidate frame
    layer_frame: np.ndarray  # (4, 4)

    @classmethod
    def at(cls, position: np.ndarray | list[float], quaternion: np.ndarray | list[float], rotation: float = 0.0,
           size: np.ndarray | list[float] | tuple[float, float, float] | None = None) -> Candidate:
        p = np.asarray(position, dtype=np.float64)
        q = np.asarray(quaternion, dtype=np.float64)
        s = np.asarray(size if size is not None else DEFAULT_SEGMENT_SIZE, dtype=np.float64)
        frame = np.eye(4)
        frame[:3, :3] = quat_to_matrix(q) @ rot_z(rotation) @ _FLIP
        frame[:3, 3] = p
        return cls(p, q / np.linalg.norm(q), float(rotation), s, frame)

    @property
    def tilt(self) -> float:
        return tilt_of(self.quaternion)

    @property
    def volume(self) -> float:
        return float(np.prod(self.size))

    @property
    def footprint(self) -> float:
        """Area of the candidate's layer-plane cross-section (x * y)."""
        return float(self.size[0] * self.size[1])

    @property
    def world_to_layer(self) -> np.ndarray:
        return invert(self.layer_frame)

    def solid_layer(self) -> m3d.Manifold:
        """The candidate in layer coordinates (axis-aligned, centred at the origin)."""
        return box(self.size)

    def solid_world(self) -> m3d.Manifold:
        return box(self.size, self.layer_frame)


def to_frame(points: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Apply ``t : (4, 4)`` to ``points : (n, 3)``, column by column (faster than ``P @ R.T`` here)."""
    r, o = t[:3, :3], t[:3, 3]
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return np.stack([
        r[0, 0] * x + r[0, 1] * y + r[0, 2] * z + o[0],
        r[1, 0] * x + r[1, 1] * y + r[1, 2] * z + o[1],
        r[2, 0] * x + r[2, 1] * y + r[2, 2] * z + o[2],
    ], axis=1)
