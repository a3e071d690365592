"""``deepbuilder execute`` on the sim backend: dry run, real runs of both cases, the operator's y/n/q, a stop."""

from __future__ import annotations

import io
import json
import os
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from agent.execute import ExecuteOptions, Executor, execute
from simulation.execution.sim import SimRobot
from simulation.sim.cell import CellSpec
from tests.support.print_poses import above_block

HOME = np.asarray(CellSpec().home)
#: case B, cheap: pose actions, one initial block, a small SDF for the env's observation (random needs none, the
#: env does)
PRINT_CFG = {"action_mode": "pose", "initial_blocks": [1, 1], "encoder": "cp1", "sdf_shape": [16, 16, 16]}


def _record(out: Path) -> dict[str, Any]:
    return json.loads((out / "record.json").read_text())


def _robot_a() -> SimRobot:
    return SimRobot(CellSpec(), tool="gripper", payload=(0.12, 0.12, 0.08), render_size=(64, 48))


def test_dry_run_moves_nothing_and_writes_the_record(tmp_path: Path) -> None:
    robot = _robot_a()
    code = execute(ExecuteOptions(case="a", actions=3, dry_run=True, out=str(tmp_path)), robot,
                   stdout=io.StringIO())
    assert code == 0
    np.testing.assert_array_equal(robot.joints(), HOME)
    steps = _record(tmp_path)["episodes"][0]["actions"]
    assert len(steps) == 3 and steps[2]["status"] == "dry_run"
    assert all(not m["moved"] for m in steps[2]["motions"]) and steps[2]["plan"]["path"]


def test_case_a_random_executes_and_records(tmp_path: Path) -> None:
    out = io.StringIO()
    assert execute(ExecuteOptions(case="a", actions=3, out=str(tmp_path), images=True, image_size=(64, 48)),
                   stdout=out) == 0
    rec = _record(tmp_path)
    steps = rec["episodes"][0]["actions"]
    assert rec["backend"] == "sim" and len(steps) == 3 and "episode 0 action 2" in out.getvalue()
    done = [s for s in steps if s["status"] == "executed"]
    assert done, [s["status"] for s in steps]
    names = [m["name"] for m in done[0]["motions"]]
    assert names == ["pick_down", "pick_up", "approach", "return"]
    assert all(m["completed"] for m in done[0]["motions"])
    assert done[0]["sensed"]["block_count"] == 1
    assert all(Path(s["image"]).is_file() for s in steps)


def test_case_b_prints_along_the_tool_path(tmp_path: Path) -> None:
    ex = Executor(ExecuteOptions(case="b", actions=1, out=str(tmp_path), config=PRINT_CFG), stdout=io.StringIO())

    class OnTheBlock:
        def predict(self, obs: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
            block = ex.scene_backend.call("state", {})["blocks"][0]
            frame = np.asarray(block["frame"])
            cfg = ex.scene_backend.scene.cfg
            return np.asarray(above_block(cfg, {"position": frame[:3, 3].tolist(), "size": block["size"]})), None

    ex.policy = OnTheBlock()
    assert ex.run() == 0
    rec = _record(tmp_path)
    step = rec["episodes"][0]["actions"][0]
    assert step["status"] == "executed" and step["printed"], step
    assert [m["name"] for m in step["motions"]] == ["approach", "print", "return"]
    # the Cartesian path: one way point per tool path way point, the start and the lift
    assert step["motions"][1]["waypoints"] == step["toolpath"]["waypoints"] + 2
    assert step["sensed"]["segment_count"] == 1
    assert Path(rec["episodes"][0]["export"]).read_bytes()[:4] == b"glTF"


def test_case_b_random_runs(tmp_path: Path) -> None:
    assert execute(ExecuteOptions(case="b", actions=2, out=str(tmp_path), config=PRINT_CFG),
                   stdout=io.StringIO()) == 0
    steps = _record(tmp_path)["episodes"][0]["actions"]
    assert len(steps) == 2 and all("sensed" in s for s in steps)


def test_confirm_no_skips_and_quit_stops(tmp_path: Path) -> None:
    robot = _robot_a()
    code = execute(ExecuteOptions(case="a", actions=6, confirm=True, out=str(tmp_path)), robot,
                   stdin=io.StringIO("n\nq\n"), stdout=io.StringIO())
    assert code == 130
    rec = _record(tmp_path)
    statuses = [s["status"] for s in rec["episodes"][0]["actions"]]
    assert "skipped" in statuses and statuses[-1] == "stopped_by_operator", statuses
    assert statuses.index("skipped") < len(statuses) - 1 and rec["stopped"]
    np.testing.assert_array_equal(robot.joints(), HOME)  # neither moved


class _InterruptedRobot(SimRobot):
    """SIGINT arrives while the first motion runs."""

    def execute(self, trajectory: np.ndarray, speed_scale: float = 1.0, times: np.ndarray | None = None) -> Any:
        os.kill(os.getpid(), signal.SIGINT)
        return super().execute(trajectory, speed_scale, times)


def test_sigint_stops_the_motion_and_writes_the_record(tmp_path: Path) -> None:
    robot = _InterruptedRobot(CellSpec(), tool="gripper", payload=(0.12, 0.12, 0.08))
    code = execute(ExecuteOptions(case="a", actions=6, out=str(tmp_path)), robot, stdout=io.StringIO())
    assert code == 130
    rec = _record(tmp_path)
    assert rec["stopped"] and "SIGINT" in rec["stop_reason"]
    moved = [m for s in rec["episodes"][0]["actions"] for m in s["motions"]]
    assert moved and moved[0]["stopped"] and moved[0]["reason"] == "stop requested"


def test_the_cli_runs_execute(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from agent.cli import main

    assert main(["execute", "--random", "--case", "a", "--actions", "1", "--dry-run", "--out", str(tmp_path)]) == 0
    assert _record(tmp_path)["dry_run"]
    with pytest.raises(SystemExit, match="--random"):
        main(["execute", "--out", str(tmp_path)])
