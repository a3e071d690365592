from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from services.schemas import Mesh, Pose


def test_pose_normalises_quaternion() -> None:
    p = Pose(position=[0, 0, 1], quaternion=[0, 0, 0, 2])
    assert p.quaternion == [0, 0, 0, 1]


@pytest.mark.parametrize(
    "bad",
    [
        {"position": [0, 0]},
        {"position": [0, 0, math.nan]},
        {"position": [0, 0, 0], "quaternion": [0, 0, 0, 0]},
        {"position": [0, 0, 0], "quaternion": [0, 0, math.inf, 1]},
    ],
)
def test_pose_rejects(bad: dict) -> None:
    with pytest.raises(ValidationError):
        Pose(**bad)


def test_mesh_arrays_round_trip() -> None:
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    f = np.array([[0, 1, 2]])
    m = Mesh.from_arrays(v, f)
    v2, f2 = Mesh.model_validate(m.model_dump()).arrays()
    assert v2.shape == (3, 3) and f2.shape == (1, 3)
    np.testing.assert_array_equal(v2, v)
    with pytest.raises(ValidationError):
        Mesh(vertices=[[0, 0]], faces=[])
