"""Briefs (issue 35): the JSON models and their one-line errors, the shipped library, the exact checks on real
structures printed by the printing scene, and the goal vectors' distance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from agent import briefs
from agent.briefs import checks
from agent.briefs.geometry import columns, grid_axes
from agent.briefs.models import SHAPES, draw
from simulation.sim.printing_cell import action_into
from simulation.worker.scenes.printing import PrintingConfig, PrintingScene

BLOCKS = [{"position": [-0.82, 0.1, 0.045], "size": [0.09, 0.09, 0.09], "yaw": 0.3},
          {"position": [-0.64, -0.1, 0.045], "size": [0.09, 0.09, 0.09], "yaw": 0.0}]


def test_the_library_ships_every_family_with_held_out_briefs() -> None:
    lib = briefs.library()
    assert {b.kind for b in lib.values()} == set(briefs.FAMILIES)
    held = briefs.select("held_out")
    assert {b.kind for b in held} >= {"column", "canopy", "shape"}
    assert not set(b.name for b in held) & set(b.name for b in briefs.select("train"))
    # held-out shapes are shapes never trained on
    trained_shapes = {b.shape for b in briefs.select("train:shape")}  # type: ignore[union-attr]
    assert not trained_shapes & {b.shape for b in briefs.select("held_out:shape")}  # type: ignore[union-attr]
    assert [b.name for b in briefs.select("column-low,held_out:canopy")] == ["canopy-heldout", "column-low"]
    pyproject = (Path(__file__).parents[2] / "pyproject.toml").read_text()
    assert 'agent = ["briefs/library/*.json", "briefs/library/*.stl"]' in pyproject  # shipped as package data


@pytest.mark.parametrize(("text", "message"), [
    ('{"name": "x", "kind": "column", "at": [-0.8, 0], "height": 2}', "expected height to be valid .*got 2$"),
    ('{"name": "x", "kind": "tower"}', "does not match any of the expected tags"),
    ('{"name": "x", "kind": "column", "at": [-0.8, 0], "height": 0.2, "colour": 1}', "expected colour"),
    ('{"name": "b", "kind": "bridge", "scene": {"initial_blocks": [1, 3]}}', "two initial blocks"),
    ('{"name": "s", "kind": "shape", "shape": "dome", "at": [0, 0]}', "expected a shape of"),
    ("{not json", "invalid JSON"),
    ("no-such-brief", "expected a brief file, a JSON object or a library brief"),
])
def test_a_bad_brief_is_one_line_expected_vs_got(text: str, message: str) -> None:
    with pytest.raises(briefs.BriefError, match=message) as exc:
        briefs.load(text)
    assert "\n" not in str(exc.value)


def test_a_brief_file_loads_and_draws_within_its_ranges(tmp_path: Path) -> None:
    path = tmp_path / "mine.json"
    path.write_text(json.dumps({"name": "mine", "kind": "column", "at": [[-0.8, -0.7], 0.05],
                                "height": [0.2, 0.3]}))
    brief = briefs.load(path)
    rng = np.random.default_rng(0)
    goals = [draw(brief, rng, BLOCKS) for _ in range(20)]
    xs, ys, hs = np.array([g.params for g in goals]).T
    assert xs.min() >= -0.8 and xs.max() <= -0.7 and np.all(ys == 0.05)
    assert hs.min() >= 0.2 and hs.max() <= 0.3 and hs.std() > 0.01
    on_block = draw(briefs.load("column-on-block"), np.random.default_rng(1), BLOCKS)
    assert on_block.params[:2] in [(-0.82, 0.1), (-0.64, -0.1)]


def test_a_canopy_draws_its_sides_within_their_ranges() -> None:
    brief = briefs.load("canopy-varied")
    rng = np.random.default_rng(0)
    x0, y0, x1, y1, h = np.array([draw(brief, rng, BLOCKS).params for _ in range(50)]).T
    for side in (x1 - x0, y1 - y0):
        assert side.min() >= 0.08 - 1e-9 and side.max() <= 0.18 + 1e-9 and side.std() > 0.02
    assert np.all(h == 0.09) and np.all((x0 + x1) / 2 <= -0.72 + 1e-9)
    fixed = draw(briefs.load("canopy-small"), np.random.default_rng(0), BLOCKS).params
    assert fixed[2] - fixed[0] == pytest.approx(0.12) and fixed[3] - fixed[1] == pytest.approx(0.12)
    with pytest.raises(briefs.BriefError, match="expected size"):
        briefs.load('{"name": "c", "kind": "canopy", "center": [-0.8, 0], "size": [[0.1, 0.7], 0.1], "height": 0.09}')


def test_rays_read_a_box_mesh_exactly() -> None:
    from geometry_service.lib.mesh import box, from_manifold

    frame = np.eye(4)
    frame[:3, 3] = [-0.75, 0.0, 0.15]
    v, f = from_manifold(box((0.1, 0.1, 0.1), frame))  # a floating box: 0.1..0.2 m
    xs, ys = grid_axes((-0.75, 0.0), (0.5, 0.5), 0.01)
    cols = columns(v, f, xs, ys)
    tops, bottoms = cols.tops(), cols.bottoms()
    assert np.isclose(tops.max(), 0.2) and np.nanmin(bottoms) == pytest.approx(0.1)
    assert (tops > 0).sum() == 100  # 10 x 10 rays under a 10 cm square
    occ = cols.occupancy(0.5)
    assert occ.sum() == 1000 and occ[:, :, :10].sum() == 0


def _scene(**cfg: object) -> PrintingScene:
    return PrintingScene(PrintingConfig(**{"action_mode": "pose", "pose_height": "structure", "encoder": "none",
                                           "material": "rigid", **cfg}), Path("/tmp"))  # type: ignore[arg-type]


def _cols(scene: PrintingScene) -> checks.Columns:
    mesh = scene.state_mesh(None)  # type: ignore[arg-type]
    return checks.read_columns(mesh["vertices"], mesh["faces"], scene.cfg)


def _print_at(scene: PrintingScene, x: float, y: float) -> bool:
    from simulation.worker.scenes.printing_spec import ActArgs

    return bool(scene.act(ActArgs(action=action_into(scene.cfg, x, y, 0.01)))["printable"])


def test_column_and_shape_checks_on_a_printed_column() -> None:
    """Two segments on the table at a point: the column brief up to 17 cm succeeds there, not at 30 cm and not
    10 cm away; the wall's IoU of one column is a third at most; the bridge between two blocks is not met."""
    scene = _scene(initial_blocks=(0, 0))
    try:
        from simulation.worker.scenes.printing_spec import ResetArgs

        scene.reset(ResetArgs(seed=0))
        assert _print_at(scene, -0.8, 0.0) and _print_at(scene, -0.8, 0.0)
        cols = _cols(scene)
        column = briefs.parse({"name": "c", "kind": "column", "at": [-0.8, 0.0], "height": 0.17})
        ok = checks.check(draw(column, np.random.default_rng(0), []), cols, scene.cfg)
        assert ok.success and ok.distance == 0 and ok.details["top"] > 0.15
        high = checks.check(draw(column.model_copy(update={"height": 0.3}), np.random.default_rng(0), []),
                            cols, scene.cfg)
        assert not high.success and 0.1 < high.distance < 0.6
        away = column.model_copy(update={"at": (-0.7, 0.0)})
        assert not checks.check(draw(away, np.random.default_rng(0), []), cols, scene.cfg).success
        wall = briefs.parse({"name": "w", "kind": "shape", "shape": "wall", "at": [-0.8, 0.0]})
        res = checks.check(draw(wall, np.random.default_rng(0), []), cols, scene.cfg)
        assert not res.success and 0.05 < res.details["iou"] < 0.4
    finally:
        scene.close()


def test_bridge_check_sees_the_blocks_joined() -> None:
    scene = _scene(block_positions=[(-0.84, 0.0, 0.0), (-0.68, 0.0, 0.0)])
    try:
        from simulation.worker.scenes.printing_spec import ResetArgs

        start = scene.reset(ResetArgs(seed=0))
        goal = draw(briefs.load("bridge"), np.random.default_rng(0), start["blocks"])
        before = checks.check(goal, _cols(scene), scene.cfg)
        assert not before.success and before.distance == 1.0
        assert _print_at(scene, -0.76, 0.0)  # over the gap, lowered onto both tops: a lintel
        after = checks.check(goal, _cols(scene), scene.cfg)
        assert after.success and after.details["connected"]
    finally:
        scene.close()


def test_goal_distance_is_zero_on_its_own_map_and_vectorised() -> None:
    cfg = PrintingConfig(encoder="heights16")
    goal = draw(briefs.load("column-low"), np.random.default_rng(3), BLOCKS)
    d = checks.desired_map(goal, cfg)
    assert d.shape == (256,) and (d > 0).sum() >= 2 and (d < 0).sum() > 0
    empty = np.zeros(256)
    built = np.where(d > 0, d, 0.0)
    assert 0.8 < checks.goal_distance(empty, d) < 1.0  # all of it lacks, less the tolerance
    assert checks.goal_distance(built, d) == 0 and checks.goal_met(built, d, 0.5)
    assert checks.goal_distance(built, built) == 0  # hindsight: what was built is a goal met
    batch = checks.goal_distance(np.stack([empty, built, built + 0.1 * (d == 0)]), np.stack([d, d, d]))
    assert batch.shape == (3,) and batch[0] > 0.8 and batch[1] == 0 and batch[2] > 0  # extra costs
    assert set(SHAPES) == {"wall", "stair", "arch", "overhang"}


def test_the_structural_verdict_reads_the_scenes_fe() -> None:
    assert checks.structural_holds({"fe_utilisation": 0.3}) is True
    assert checks.structural_holds({"fe_utilisation": 1.4}) is False
    assert checks.structural_holds({"fe_utilisation": float("nan")}) is None  # the FE did not run
    assert checks.structural_holds({}) is None
    brief = briefs.parse({"name": "c", "kind": "column", "at": [-0.8, 0.0], "height": 0.09, "structural": True})
    goal = draw(brief, np.random.default_rng(0), [])
    cfg = PrintingConfig()
    xs, ys = grid_axes(cfg.field_center, cfg.field_size, 0.01)
    from geometry_service.lib.mesh import box, from_manifold

    frame = np.eye(4)
    frame[:3, 3] = [-0.8, 0.0, 0.05]
    cols = columns(*from_manifold(box((0.09, 0.09, 0.1), frame)), xs, ys)
    assert checks.check(goal, cols, cfg, holds=True).success
    failed = checks.check(goal, cols, cfg, holds=False)
    assert not failed.success and failed.details["structural"] is False
    assert checks.check(goal, cols, cfg).details["structural"].startswith("not checked")
