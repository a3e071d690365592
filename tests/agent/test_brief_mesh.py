"""A shape brief's target as a mesh file (issue 35): a mesh of a library shape's boxes is that shape -- the same goal
vectors and the same exact check through the in-process goal env, on an empty field and after a few prints; every
bad mesh is one line (expected vs got, what to do), also as ``deepbuilder design``'s exit 2; the library's round
arch ships as package data."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, cast

import gymnasium as gym
import numpy as np
import pytest
import trimesh
from trimesh.transformations import translation_matrix

import agent.envs  # noqa: F401  (registration)
from agent import briefs
from agent.briefs import checks
from agent.briefs.models import SHAPES, draw
from agent.envs.goal_printing import PrintingGoalEnv
from simulation.sim.printing_cell import action_into


def boxes_mesh(name: str, scale: float = 1.0) -> trimesh.Trimesh:
    """The library shape's boxes as one closed mesh (their union), lengths times ``scale``."""
    parts = [trimesh.creation.box((sx * scale, sy * scale, sz * scale), translation_matrix((x * scale, y * scale,
                                                                                           z * scale)))
             for x, y, z, sx, sy, sz in SHAPES[name]]
    return trimesh.boolean.union(parts, engine="manifold")


def write_brief(folder: Path, mesh: str, **fields: Any) -> Path:
    path = folder / "brief.json"
    path.write_text(json.dumps({"name": "mine", "kind": "shape", "mesh": mesh, "at": [-0.75, 0.0], **fields}))
    return path


@pytest.mark.parametrize(("shape", "units", "origin"), [("wall", "mm", "centre"), ("stair", "m", "model")])
def test_a_mesh_of_a_library_shape_is_that_shape(shape: str, units: str, origin: str, tmp_path: Path) -> None:
    """Exported as STL (the wall in mm as from Rhino, the stair in m taken as is), briefed beside the library
    brief with the same placement ranges: the goal env's desired goal and the exact check agree on the empty field
    and on what the scripted policy printed for the library shape."""
    lib = briefs.load(f"shape-{shape}")
    (tmp_path / "parts").mkdir()
    boxes_mesh(shape, 1000.0 if units == "mm" else 1.0).export(tmp_path / "parts" / f"{shape}.stl")
    fields = lib.model_dump(include={"at", "yaw_deg", "iou", "max_actions"})
    mesh = briefs.load(write_brief(tmp_path, f"parts/{shape}.stl", units=units, origin=origin, **fields))
    assert mesh.shape == "mesh" and mesh.target_mesh is not None  # type: ignore[union-attr]
    env = cast(PrintingGoalEnv, gym.make("deepbuilder/PrintingGoalLocal-v0", briefs=[lib], obs_noise_std=0.0,
                                         config={"material": "rigid", "initial_blocks": [0, 0]}).unwrapped)
    try:
        obs_lib, _ = env.reset(seed=4, options={"brief": lib})
        goal_lib = env.goal
        obs_mesh, _ = env.reset(seed=4, options={"brief": mesh})
        goal_mesh = env.goal
        assert goal_lib is not None and goal_mesh is not None and goal_mesh.mesh is not None
        assert goal_mesh.params == goal_lib.params and abs(goal_lib.params[2]) > 0.01  # placed and turned alike
        np.testing.assert_array_equal(obs_mesh["desired_goal"], obs_lib["desired_goal"])
        assert (obs_lib["desired_goal"] > 0).sum() >= 6
        empty = env.check_now()
        cols = _cols(env)
        assert empty.as_dict() == checks.check(goal_lib, cols, env.scene_cfg).as_dict()
        assert not empty.success and empty.details["iou"] == 0
        printed = 0  # each box's centre once per segment of its height, turned as the box (some prints fail)
        for x, y, _, _, _, sz, yaw in goal_lib.boxes:
            for _ in range(round(sz / env.scene_cfg.segment_size[2])):
                turn = (yaw + math.pi / 2) % math.pi - math.pi / 2
                action = np.asarray(action_into(env.scene_cfg, x, y, 0.01, turn), dtype=np.float32)
                printed += bool(env.step(action)[4]["printable"])
        assert printed >= 2
        built = env.check_now()
        cols = _cols(env)
        assert built.as_dict() == checks.check(goal_lib, cols, env.scene_cfg).as_dict()
        assert built.details["iou"] > 0.1
        occ = cols.occupancy(env.scene_cfg.volume_height)
        np.testing.assert_array_equal(checks.target_occupancy(goal_mesh, cols, occ.shape[2]),
                                      checks.target_occupancy(goal_lib, cols, occ.shape[2]))
    finally:
        env.close()


def _cols(env: PrintingGoalEnv) -> checks.Columns:
    mesh = env.backend.call("state_mesh", {})
    return checks.read_columns(mesh["vertices"], mesh["faces"], env.scene_cfg)


def test_boxes_on_grid_points_read_as_their_mesh(tmp_path: Path) -> None:
    """Placed where the boxes' sides fall on the 1 cm grid's points (x = -0.8, turned 90 deg): the boxes are read at
    the rays' jittered points, as a mesh is, so they agree there too (every library shape, as is)."""
    from simulation.worker.scenes.printing_spec import PrintingConfig

    cfg = PrintingConfig(encoder="heights16")
    cols = checks.read_columns(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), cfg)
    for name in SHAPES:
        boxes_mesh(name).export(tmp_path / f"{name}.stl")
        for yaw in (0.0, 90.0):
            spec = {"name": name, "kind": "shape", "at": [-0.8, 0.0], "yaw_deg": yaw}
            lib = draw(briefs.parse({**spec, "shape": name}), np.random.default_rng(0), [])
            mesh = draw(briefs.parse({**spec, "mesh": f"{name}.stl", "origin": "model"}, base_dir=tmp_path),
                        np.random.default_rng(0), [])
            assert np.array_equal(checks.desired_map(lib, cfg), checks.desired_map(mesh, cfg)), (name, yaw)
            a, b = checks.target_occupancy(lib, cols, 50), checks.target_occupancy(mesh, cols, 50)
            assert np.array_equal(a, b) and a.sum() == round(sum(s[3] * s[4] * s[5] for s in SHAPES[name]) / 1e-6)


def test_the_library_ships_a_round_arch_as_a_mesh() -> None:
    brief = briefs.load("shape-arch-mesh")
    assert brief.split == "held_out" and brief.units == "mm"  # type: ignore[union-attr]
    target = brief.target_mesh  # type: ignore[union-attr]
    assert target is not None and target.extents == pytest.approx((0.27, 0.09, 0.27))
    assert (briefs.LIBRARY_DIR / "arch.stl").stat().st_size < 20_000
    pyproject = (Path(__file__).parents[2] / "pyproject.toml").read_text()
    assert '"briefs/library/*.stl"' in pyproject  # the mesh ships beside the JSON briefs
    from simulation.worker.scenes.printing_spec import PrintingConfig

    cfg = PrintingConfig(encoder="heights16")
    cols = checks.read_columns(np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64), cfg)
    arch = draw(brief, np.random.default_rng(2), [])
    boxes = draw(briefs.load("shape-arch-heldout"), np.random.default_rng(2), [])
    assert arch.params == boxes.params
    round_, square = checks.target_occupancy(arch, cols, 50), checks.target_occupancy(boxes, cols, 50)
    volume = round_.sum() * 1e-6  # 27 x 9 x 27 cm less the opening: 9 cm wide, 13.5 cm high and a half disc on it
    assert volume == pytest.approx(0.27 * 0.09 * 0.27 - 0.09 * (0.09 * 0.135 + math.pi * 0.045**2 / 2), rel=0.02)
    assert 0.85 < (round_ & square).sum() / (round_ | square).sum() < 1.0  # near the box arch, not it
    assert arch.as_dict()["mesh"].endswith("arch.stl")


def _open_box(path: Path) -> None:
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    trimesh.Trimesh(box.vertices, box.faces[:-2]).export(path)


BAD: list[tuple[str, Any, dict[str, Any], str]] = [
    ("missing", None, {}, r"expected the mesh file 'arch.stl' \(.*\) to exist \(a path relative to the brief"),
    ("format", "arch.3dm", {}, r"to be one of STL, OBJ, PLY, GLB, OFF .*got '.3dm'; export the model from Rhino"),
    ("unreadable", b"ply\nformat nonsense\n", {}, r"to be a readable mesh, got"),
    ("empty", b"", {}, r"got an empty file"),
    ("no faces", "v 0 0 0\nv 1 0 0\n", {}, r"to hold a mesh with faces, got none read"),
    ("open", _open_box, {}, r"to be a closed \(watertight\) volume, got a surface with \d+ open"),
    ("flat", trimesh.creation.box((0.2, 0.2, 0.004)), {}, r"at least 1 cm thick .*got a degenerate one of 0.2 x"),
    ("too big", trimesh.creation.box((270.0, 90.0, 270.0)), {},
     r"to fit the play field \(0.5 x 0.5 m, 0.5 m high\), got 270 x 90 x 270 m .*add \"units\": \"mm\""),
    ("below the table", trimesh.creation.box((0.1, 0.1, 0.1)), {"origin": "model"}, r"to stand on the table"),
    ("not a mesh shape", trimesh.creation.box((0.1, 0.1, 0.1)), {"shape": "wall"},
     r"expected mesh, units and origin only with shape 'mesh', got shape 'wall'"),
    ("bad units", trimesh.creation.box((0.1, 0.1, 0.1)), {"units": "inch"}, r"expected units to be valid"),
]


def _write_bad(folder: Path, content: Any) -> str:
    """The bad mesh of a case in ``folder``; its name as the brief gives it."""
    if content is None:
        return "arch.stl"
    if isinstance(content, str) and content.endswith(".3dm"):
        return content
    suffix = ".obj" if isinstance(content, str) else ".ply" if isinstance(content, bytes) and content else ".stl"
    path = folder / f"target{suffix}"
    if isinstance(content, trimesh.Trimesh):
        content.export(path)
    elif callable(content):
        content(path)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path.name


@pytest.mark.parametrize(("case", "content", "fields", "message"), BAD, ids=[b[0] for b in BAD])
def test_a_bad_mesh_is_one_line(case: str, content: Any, fields: dict[str, Any], message: str,
                                tmp_path: Path) -> None:
    name = _write_bad(tmp_path, content)
    path = write_brief(tmp_path, name, **fields)
    with pytest.raises(briefs.BriefError, match=message) as exc:
        briefs.load(path)
    assert "\n" not in str(exc.value) and str(exc.value).startswith(str(path))


def test_a_mesh_path_is_the_brief_files_not_the_working_directorys(tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "brief").mkdir()
    boxes_mesh("wall").export(tmp_path / "brief" / "wall.stl")
    path = write_brief(tmp_path / "brief", "wall.stl")
    monkeypatch.chdir(tmp_path)
    assert briefs.load(path).target_mesh is not None  # type: ignore[union-attr]
    with pytest.raises(briefs.BriefError, match="to exist"):  # a JSON text: the working directory's
        briefs.load(path.read_text())
    assert briefs.load(json.dumps({**json.loads(path.read_text()), "mesh": str(tmp_path / "brief" / "wall.stl")}))


def test_design_with_a_bad_mesh_brief_is_exit_2_in_one_line(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    from agent.cli.main import main

    _open_box(tmp_path / "open.stl")
    with pytest.raises(SystemExit) as exc:
        main(["design", str(write_brief(tmp_path, "open.stl")), "--out", str(tmp_path / "d")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("deepbuilder design: ") and "closed (watertight) volume" in err and "\n" not in err
    assert "Traceback" not in err and not (tmp_path / "d").exists()
