"""Every format reads back with an independent reader and holds what was written."""

from __future__ import annotations

import csv
import io
from typing import Any

import numpy as np
import pytest
import rhino3dm
import trimesh

from geometry_service.errors import GeometryInputError, UnsupportedFormat
from geometry_service.lib.booleans import PrintState
from geometry_service.lib.candidate import Candidate
from geometry_service.lib.export import PathData, export
from geometry_service.lib.printability import evaluate
from geometry_service.lib.toolpath import ToolPath, plan
from tests.geometry_service.conftest import BLOCK


@pytest.fixture
def path(block: PrintState, down: np.ndarray) -> ToolPath:
    return plan(evaluate(block.solid, Candidate.at([0.0, 0.0, BLOCK + BLOCK / 2 - 0.02], down)))


def _load(data: bytes, fmt: str, **kw: Any) -> Any:
    """trimesh's loader, typed loosely (it returns a mesh, a path or a scene)."""
    return trimesh.load(io.BytesIO(data), file_type=fmt, **kw)


def _data(p: ToolPath) -> PathData:
    return PathData(p.positions, p.extrude, p.layer, p.quaternion)


@pytest.mark.parametrize("fmt", ["stl", "obj", "ply", "glb"])
def test_state_mesh_round_trips(block: PrintState, fmt: str) -> None:
    data, media = export(fmt, block.mesh())
    loaded = _load(data, fmt, force="mesh")
    assert loaded.volume == pytest.approx(block.volume, rel=1e-5)
    assert media


def test_stl_tool_path_is_beads(path: ToolPath) -> None:
    data, _ = export("stl", None, _data(path))
    beads = _load(data, "stl", force="mesh")
    n_moves = int(path.extrude[1:].sum())
    assert len(beads.faces) == 12 * n_moves
    assert beads.volume == pytest.approx(path.extrude_length * 0.004 * 0.003, rel=1e-6)  # bead width x layer height


def test_obj_and_ply_carry_polylines(block: PrintState, path: ToolPath) -> None:
    obj = export("obj", block.mesh(), _data(path))[0].decode()
    lines = [ln for ln in obj.splitlines() if ln.startswith("l ")]
    assert sum(len(ln.split()) - 2 for ln in lines) == int(path.extrude[1:].sum())  # one edge per extruding move
    ply = export("ply", block.mesh(), _data(path))[0].decode()
    assert f"element edge {int(path.extrude[1:].sum())}" in ply


def test_glb_holds_state_and_path(block: PrintState, path: ToolPath) -> None:
    scene = _load(export("glb", block.mesh(), _data(path))[0], "glb")
    kinds = {type(g).__name__ for g in scene.geometry.values()}
    assert kinds == {"Trimesh", "Path3D"}


def test_rhino_3dm_has_state_and_path_on_layers(block: PrintState, path: ToolPath) -> None:
    model: Any = rhino3dm.File3dm.FromByteArray(export("3dm", block.mesh(), _data(path))[0])  # type: ignore[arg-type]
    assert [layer.Name for layer in model.Layers] == ["state", "toolpath", "travel"]
    meshes = [o for o in model.Objects if isinstance(o.Geometry, rhino3dm.Mesh)]
    curves = [o for o in model.Objects if o.Attributes.Name == "extrude"]
    assert len(meshes) == 1 and len(meshes[0].Geometry.Vertices) == 8
    assert curves and model.Settings.ModelUnitSystem == rhino3dm.UnitSystem.Meters


def test_csv_rows_are_waypoints(path: ToolPath) -> None:
    rows = list(csv.DictReader(io.StringIO(export("csv", None, _data(path))[0].decode())))
    assert len(rows) == len(path.positions)
    assert np.allclose([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows], path.positions, atol=1e-8)
    assert [r["extrude"] == "1" for r in rows] == path.extrude.tolist()


def test_bad_export_requests(block: PrintState) -> None:
    with pytest.raises(UnsupportedFormat, match="expected a format in"):
        export("step", block.mesh())
    with pytest.raises(GeometryInputError, match="tool path for CSV"):
        export("csv", block.mesh())
    with pytest.raises(GeometryInputError, match="neither"):
        export("stl")
