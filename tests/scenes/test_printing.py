"""The ``printing`` scene (case B) in-process: real pybullet, OMPL, the geometry library and the deformation.

Actions that print are found by closed-form IK above the initial blocks the reset reply describes
(:mod:`tests.support.print_poses`), in both action modes; collisions of each class are provoked on purpose.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from services.errors import InvalidInput
from simulation.worker.scenes.printing import (
    ActArgs,
    ExportArgs,
    PoseArgs,
    PrintingConfig,
    PrintingScene,
    ResetArgs,
    ScreenshotArgs,
    ToolpathArgs,
)
from simulation.worker.scenes.printing_spec import NoArgs
from tests.support.print_poses import above_block, print_action


def make(tmp_path: Path, **cfg: object) -> PrintingScene:
    base: dict[str, object] = {"encoder": "none", "material": "rigid"}
    base.update(cfg)
    return PrintingScene(PrintingConfig(**base), tmp_path)  # type: ignore[arg-type]


@pytest.fixture(params=["joints", "pose"])
def scene(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[PrintingScene]:
    s = make(tmp_path, action_mode=request.param)
    yield s
    s.close()


def test_reset_places_seeded_blocks_without_overlap(tmp_path: Path) -> None:
    s = make(tmp_path, initial_blocks=(3, 3))
    a, b, c = (s.reset(ResetArgs(seed=k)) for k in (11, 11, 12))
    s.close()
    assert a["blocks"] == b["blocks"] and a["blocks"] != c["blocks"]
    assert len(a["blocks"]) == 3 and a["block_count"] == 3 and a["segment_count"] == 0
    xy = np.array([blk["position"][:2] for blk in a["blocks"]])
    gaps = [np.linalg.norm(xy[i] - xy[j]) for i in range(3) for j in range(i + 1, 3)]
    assert min(gaps) >= 0.09 * math.sqrt(2) - 1e-9  # circumscribed circles apart: no overlap
    assert np.all(np.abs(xy - np.array([-0.75, 0.0])) <= 0.2 + 1e-9)  # inside the block region
    assert a["height_after"] == pytest.approx(0.09)


def test_initial_block_count_range(tmp_path: Path) -> None:
    s = make(tmp_path, initial_blocks=(0, 2))
    counts = {len(s.reset(ResetArgs(seed=k))["blocks"]) for k in range(40)}
    s.close()
    assert counts == {0, 1, 2}
    with pytest.raises(ValidationError, match="at least one initial block"):
        PrintingConfig(initial_blocks=(0, 2), seed_on_table=False)


def test_print_on_a_block_then_on_the_segment(scene: PrintingScene) -> None:
    r = scene.reset(ResetArgs(seed=3))
    cfg = scene.cfg
    first = scene.act(ActArgs(action=above_block(cfg, r["blocks"][0], overlap=0.01)))
    assert (first["collision"], first["reachable"], first["printable"]) == ("none", True, True)
    assert first["printability_reason"] == "ok" and 0.8 < first["printability_ratio"] < 1.0
    assert first["segment_count"] == 1 and first["height_gain"] == pytest.approx(0.08, abs=2e-3)
    assert first["toolpath"]["waypoints"] > 50 and first["toolpath"]["layers"] >= 20
    assert first["segment_volume"] > 0.5 * 0.09**3
    assert first["tcp_state_distance"] == pytest.approx(0.035, abs=2e-3)  # 45 mm half-candidate - 10 mm overlap
    assert first["tcp_tilt"] == pytest.approx(0.0, abs=1e-6)
    assert first["displacement_max"] < 1e-4  # rigid
    x, y, _ = r["blocks"][0]["position"]
    top = first["height_after"]
    second = scene.act(ActArgs(action=print_action(cfg, x, y, top + 0.045 - 0.01)))
    assert second["printable"] and second["segment_count"] == 2
    assert second["height_before"] == pytest.approx(top) and second["height_gain"] > 0.07
    assert second["highest_point"][2] == pytest.approx(second["height_after"])


def test_a_cantilever_covers_area(tmp_path: Path) -> None:
    s = make(tmp_path, action_mode="pose", initial_blocks=(1, 1))
    r = s.reset(ResetArgs(seed=5))
    info = s.act(ActArgs(action=above_block(s.cfg, r["blocks"][0], overlap=0.01, dx=0.06)))
    s.close()
    assert info["printable"] and info["covered_area_gain"] > 0.002  # the part beyond the block is unsupported


def test_missed_and_tilted_candidates_do_not_print(tmp_path: Path) -> None:
    s = make(tmp_path, action_mode="pose", initial_blocks=(1, 1), seed_on_table=False)
    r = s.reset(ResetArgs(seed=5))
    x, y, _ = r["blocks"][0]["position"]
    air = s.act(ActArgs(action=print_action(s.cfg, x, y, 0.3)))
    assert air["reachable"] and not air["printable"] and air["printability_reason"] == "no_intersection"
    tilted = above_block(s.cfg, r["blocks"][0])
    tilted[3] = 1.0  # the full 45 deg lean: still printable at exactly max_tilt, the scene clips nothing
    lean = s.act(ActArgs(action=tilted))
    assert lean["tcp_tilt"] == pytest.approx(math.radians(45.0), abs=1e-6)
    assert air["segment_count"] == lean["segment_count"] - int(lean["printable"])
    s.close()


def test_table_is_support_only_with_permission_to_seed(tmp_path: Path) -> None:
    outcomes = {}
    for allowed in (True, False):
        s = make(tmp_path / str(allowed), action_mode="pose", initial_blocks=(1, 1), seed_on_table=allowed)
        s.reset(ResetArgs(seed=5))
        info = s.act(ActArgs(action=print_action(s.cfg, -0.95, 0.2, 0.045 - 0.005)))
        outcomes[allowed] = info
        s.close()
    assert outcomes[True]["printable"] and outcomes[True]["segment_count"] == 1
    assert not outcomes[False]["printable"] and outcomes[False]["printability_reason"] == "no_intersection"


def test_collision_classes(tmp_path: Path) -> None:
    s = make(tmp_path, action_mode="pose", initial_blocks=(1, 1))
    r = s.reset(ResetArgs(seed=5))
    x, y, _ = r["blocks"][0]["position"]
    low = print_action(s.cfg, -0.95, 0.2, 0.0)
    low[3] = 1.0  # the tip on the table, leaning 45 deg: the nozzle's rim (12 mm radius) cuts 8 mm into the table
    table = s.act(ActArgs(action=low))
    assert table["collision"] == "table" and not table["reachable"] and not table["printable"]
    state = s.act(ActArgs(action=print_action(s.cfg, x, y, 0.06)))  # the nozzle inside the block
    assert state["collision"] == "state" and state["printability_reason"] == "not_evaluated"
    assert state["segment_count"] == 0 and state["height_gain"] == 0.0
    checked = s.collision_check(PoseArgs(action=print_action(s.cfg, x, y, 0.06)))
    assert checked["collision"] == "state"
    s.close()


def test_clipping_and_bad_actions(scene: PrintingScene) -> None:
    scene.reset(ResetArgs(seed=1))
    info = scene.act(ActArgs(action=[3.0, -2.0, 0, 0, 0, 0, 5.0]))
    assert info["clipped"] and info["action"][0] == 1.0 and info["action"][6] == 1.0
    assert not scene.act(ActArgs(action=[0.0] * 7))["clipped"]
    for bad in ([0.0] * 6, [0.0] * 8, [0.0] * 6 + [float("nan")], [float("inf")] * 7):
        with pytest.raises(ValidationError):
            ActArgs(action=bad)


def test_deformation_soft_sags_rigid_does_not(tmp_path: Path) -> None:
    sag = {}
    for material in ("rigid", "ninjaflex"):
        s = make(tmp_path / material, action_mode="pose", initial_blocks=(1, 1), material=material)
        r = s.reset(ResetArgs(seed=5))
        info = s.act(ActArgs(action=above_block(s.cfg, r["blocks"][0], overlap=0.01, dx=0.06)))
        assert info["printable"]
        sag[material] = info["displacement_max"]
        s.close()
    assert sag["rigid"] < 1e-4
    assert 2e-4 < sag["ninjaflex"] < 0.02


def test_same_seed_same_episode(tmp_path: Path) -> None:
    runs = []
    for k in range(2):
        s = make(tmp_path / str(k), action_mode="pose", material="ninjaflex")
        r = s.reset(ResetArgs(seed=9))
        acts = [above_block(s.cfg, r["blocks"][0]), *np.random.default_rng(0).uniform(-1, 1, (5, 7)).tolist()]
        out = [s.act(ActArgs(action=a)) for a in acts]
        runs.append([{k: v for k, v in o.items() if k not in ("time_s", "plan")} for o in out])
        s.close()
    assert runs[0] == runs[1]
    assert runs[0][0]["printable"]


def test_commands_state_mesh_toolpath_sdf_export_screenshot(tmp_path: Path) -> None:
    s = make(tmp_path, action_mode="pose", initial_blocks=(1, 1))
    r = s.reset(ResetArgs(seed=5))
    info = s.act(ActArgs(action=above_block(s.cfg, r["blocks"][0])))
    assert info["printable"]
    st = s.state(NoArgs())
    assert len(st["segments"]) == 1 and len(st["blocks"]) == 1 and st["segment_count"] == 1
    mesh = s.state_mesh(NoArgs())
    v = np.asarray(mesh["vertices"])
    assert v[:, 2].max() == pytest.approx(info["height_after"]) and len(mesh["faces"]) >= 12
    tp = s.toolpath(ToolpathArgs(index=-1))
    assert tp["waypoints"] == info["toolpath"]["waypoints"] == len(tp["positions"])
    with pytest.raises(InvalidInput, match="segment index"):
        s.toolpath(ToolpathArgs(index=3))
    sdf = s.sdf(NoArgs())
    grid = np.frombuffer(base64.b64decode(sdf["base64"]), dtype="<f2").reshape(sdf["shape"])
    assert grid.shape == (64, 64, 64) and grid.min() < 0 < grid.max()  # inside the block and outside
    for fmt in ("glb", "3dm"):
        out = s.export(ExportArgs(format=fmt))
        assert (tmp_path / out["file"]).stat().st_size == out["bytes"] > 1000
    shot = s.screenshot(ScreenshotArgs(width=64, height=48))
    assert (tmp_path / shot["file"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s.close()


def test_max_segments_refuses_more(tmp_path: Path) -> None:
    s = make(tmp_path, action_mode="pose", initial_blocks=(1, 1), max_segments=1)
    r = s.reset(ResetArgs(seed=5))
    assert s.act(ActArgs(action=above_block(s.cfg, r["blocks"][0])))["printable"]
    with pytest.raises(InvalidInput, match="max_segments"):
        s.act(ActArgs(action=[0.0] * 7))
    s.close()


def test_an_act_before_the_first_reset_acts_on_the_seed_zero_start(tmp_path: Path) -> None:
    s = make(tmp_path, encoder="cp1")
    info = s.act(ActArgs(action=[0.0] * 7))
    s.close()
    assert info["height_before"] > 0 and info["observation"]["encoder"] == "cp1"
    assert len(info["observation"]["values"]) == 192


def test_a_path_the_nozzle_cannot_follow_beside_a_taller_block_prints_nothing(tmp_path: Path) -> None:
    """On the table 2 mm beside a block, its face aligned: printable by the paper's measure, but the nozzle's side
    runs up the block's wall on the first layers. With ``tool_clearance`` (default) nothing prints; without, it does."""
    for clearance in (True, False):
        s = make(tmp_path / str(clearance), action_mode="pose", initial_blocks=(1, 1), tool_clearance=clearance)
        s.reset(ResetArgs(seed=5))
        frame = np.asarray(s.state(NoArgs())["blocks"][0]["frame"])
        yaw = math.atan2(frame[1, 0], frame[0, 0])
        yaw = (yaw + math.pi / 4) % (math.pi / 2) - math.pi / 4  # the cuboids repeat every 90 deg
        x, y = frame[:2, 3] + (0.09 + 0.002) * np.array([math.cos(yaw), math.sin(yaw)])
        info = s.act(ActArgs(action=print_action(s.cfg, float(x), float(y), 0.045 - 0.005, rotation=-yaw)))
        s.close()
        assert info["reachable"] and info["printability_reason"] == "ok"
        if clearance:
            assert not info["printable"] and info["toolpath_failed"] and info["segment_count"] == 0
            assert info["tool_sweep"]["clear"] is False and info["tool_sweep"]["hit"] == "state"
            assert info["tool_sweep"]["depth_m"] > 1e-3 and info["time_s"]["sweep"] > 0.0
        else:
            assert info["printable"] and info["segment_count"] == 1 and info["tool_sweep"] is None
