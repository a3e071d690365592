"""``deepbuilder execute``: a trained policy (or random actions) builds on a robot backend, action by action.

Per action, as in training (the same scene class, in this process): the policy picks the action from the sensed
state; the scene's ``plan`` command validates it (P1, the collision class) and plans it (P2, the joint path from
home). Every trajectory of the action then passes the safety checks (:mod:`simulation.execution.safety`) before the
robot moves at all, and the robot backend (:mod:`simulation.execution.robot`; ``sim`` today) executes it:

* case A: home -> down to the block source (the home pose stands over it) -> grip -> up -> the planned path to the
  action pose -> release (the scene's ``act`` simulates the drop: the state advances) -> the path back home;
* case B: the planned path to the action pose -> the scene's ``act`` prints the segment (printability, tool path,
  union) -> a Cartesian path along the tool path's way points (IK per way point, nozzle orientation from the tool
  path's quaternion) -> up, and a planned path home.

Sensing is the scene's state after the act (stack measure / height, covered area, segment count); the built state
goes to the backend as its obstacles (blocks, or the structure's mesh). A human stays in the loop: ``confirm`` asks
y/n/q before each action's motion ("n" skips it, "q" stops), ``dry_run`` plans and shows but moves nothing (the
scene still simulates the action, so the episode plays on), a stop (SIGINT) halts the motion at once
(``backend.stop()``), writes the record and ends with 130.

The record (``out/record.json``): per action the action, P1's class, the plan's way points, each motion's
execution summary (way points, duration, stopped and why), case B the tool path's summary, the sensed state; images
of the cell after each action (``images``), case B the as-built structure as GLB at each episode's end.
"""

from __future__ import annotations

import json
import logging
import math
import shutil
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any, TextIO

import numpy as np

from agent.cases import CASES, Case, case_of
from simulation.execution.robot import ExecutionResult, RobotBackend
from simulation.execution.safety import SafetyError, SafetyLimits, check_trajectory, time_trajectory
from simulation.execution.sim import SimRobot
from simulation.planning.home import plan_from_home
from simulation.sim.cell import CellSpec
from simulation.sim.ur10 import NOZZLE_TCP_OFFSET, TCP_OFFSET, dh_fk
from simulation.sim.ur_ik import ik_nearest

logger = logging.getLogger(__name__)

#: the robot backends ``--backend`` offers: name -> factory(case, options). ``ros`` (roslibpy -> rosbridge -> MoveIt)
#: and ``rtde`` (ur-rtde) go here, each a :class:`~simulation.execution.robot.RobotBackend`; they move a machine, so
#: they need the token (``needs_token``).
ROBOT_BACKENDS: dict[str, Callable[[Case, ExecuteOptions], RobotBackend]] = {}
#: env kwargs of a run that belong to the manager (dropped: execution runs the scene in this process)
_HTTP_KWARGS = ("backend", "manager_url", "token", "session", "timeout_s")
#: how far the nozzle lifts after a print (m) before it goes home
LIFT_M = 0.1
#: how far (m) the gripper goes down from home onto the block source to pick a block (the source's top lies
#: ``CellSpec.source_clearance`` below the held block at home)
PICK_DEPTH_M = 0.05
EXIT_STOPPED = 130


@dataclass
class ExecuteOptions:
    """The settings of one ``execute`` run (the CLI's options)."""

    run_dir: str | None = None
    case: str | None = None
    episodes: int = 1
    actions: int | None = None
    dry_run: bool = False
    confirm: bool | None = None
    speed: float = 0.5
    out: str = "runs/exec"
    images: bool = False
    image_size: tuple[int, int] = (480, 360)
    seed: int = 0
    backend: str = "sim"
    config: dict[str, Any] = field(default_factory=dict)
    realtime: bool = False
    deterministic: bool = True


def _sim_backend(case: Case, opts: ExecuteOptions) -> RobotBackend:
    if case.name == "a":
        from simulation.worker.scenes.block_stacking_spec import BlockStackingConfig

        size = tuple(BlockStackingConfig.model_validate(opts.config).block_size)
        return SimRobot(CellSpec(), tool="gripper", payload=(float(size[0]), float(size[1]), float(size[2])),
                        realtime=opts.realtime, render_size=opts.image_size)
    return SimRobot(CellSpec(block_source=False), tool="nozzle", realtime=opts.realtime, render_size=opts.image_size)


ROBOT_BACKENDS["sim"] = _sim_backend


class Stopped(Exception):
    """The operator stopped the run (``q``, or SIGINT)."""


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = (float(v) for v in q / np.linalg.norm(q))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _rounded(q: np.ndarray | list[Any]) -> list[list[float]]:
    return np.round(np.asarray(q, dtype=np.float64), 5).tolist()


def make_env(opts: ExecuteOptions, session_dir: Path) -> tuple[Any, str, dict[str, Any], Any]:
    """The in-process env of the run (or of ``--case`` for random actions), its id and kwargs, and the policy."""
    import gymnasium as gym

    import agent.envs  # noqa: F401  (registration)

    policy = None
    if opts.run_dir is not None:
        from agent.evaluate import load_policy

        run = json.loads((Path(opts.run_dir) / "run.json").read_text())
        env_id = case_of(run["env_id"]).local_env
        kwargs = {k: v for k, v in dict(run.get("env_kwargs", {})).items() if k not in _HTTP_KWARGS}
        if opts.config:
            kwargs["config"] = {**kwargs.get("config", {}), **opts.config}
        policy = load_policy(opts.run_dir)
    else:
        env_id = CASES[opts.case or "a"].local_env
        kwargs = {"config": dict(opts.config)} if opts.config else {}
    kwargs["session_dir"] = str(session_dir)
    kwargs["obs_noise_std"] = 0.0  # the sensed state as it is
    env = gym.make(env_id, **kwargs)
    kwargs.pop("session_dir")
    return env, env_id, kwargs, policy


class Executor:
    """Runs the episodes of ``opts`` on ``robot`` (a :class:`RobotBackend`); ``ask`` reads an operator's answer
    (default: a line of stdin), ``show`` prints to the operator (default: stdout)."""

    def __init__(self, opts: ExecuteOptions, robot: RobotBackend | None = None, *, stdin: TextIO | None = None,
                 stdout: TextIO | None = None) -> None:
        self.opts = opts
        self.out = Path(opts.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.session_dir = self.out / "scene"
        self.env, self.env_id, self.env_kwargs, self.policy = make_env(opts, self.session_dir)
        self.case = case_of(self.env_id)
        if not 0.1 <= opts.speed <= 1.0:
            raise ValueError(f"expected --speed within 0.1..1.0, got {opts.speed}")
        if opts.backend not in ROBOT_BACKENDS:
            raise ValueError(f"expected a backend in {sorted(ROBOT_BACKENDS)}, got {opts.backend!r}")
        self.robot = robot if robot is not None else ROBOT_BACKENDS[opts.backend](self.case, opts)
        self.confirm = opts.confirm if opts.confirm is not None else bool(self.robot.needs_token)
        self.stdin, self.stdout = stdin or sys.stdin, stdout or sys.stdout
        self.base = self.env.unwrapped
        self.scene_backend = self.base.backend
        tool = "gripper" if self.case.name == "a" else "nozzle"
        self.cell_spec = CellSpec(block_source=self.case.name == "a")
        self.limits = SafetyLimits(cell=self.cell_spec, tool=tool)
        self.tcp_offset = TCP_OFFSET if tool == "gripper" else NOZZLE_TCP_OFFSET
        self.home = np.asarray(self.cell_spec.home, dtype=np.float64)
        self.interrupted = False
        self.record: dict[str, Any] = {
            "backend": self.robot.name, "case": self.case.name, "env_id": self.env_id,
            "env_kwargs": self.env_kwargs, "policy": opts.run_dir or "random", "dry_run": opts.dry_run,
            "confirm": self.confirm, "speed": opts.speed, "seed": opts.seed, "episodes": [], "stopped": False,
            "stop_reason": None, "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        }

    # -- the run ------------------------------------------------------------------------------------------------
    def run(self) -> int:
        """Every episode; returns the exit status (0, or 130 after a stop). The record is written either way."""
        previous = signal.getsignal(signal.SIGINT)
        in_main = True
        try:
            signal.signal(signal.SIGINT, self._on_sigint)
        except ValueError:  # not the main thread: no signal handling
            in_main = False
        code = 0
        try:
            self.robot.connect()
            if self.opts.images:
                (self.out / "images").mkdir(exist_ok=True)
            self.env.action_space.seed(self.opts.seed)
            for ep in range(self.opts.episodes):
                self._episode(ep)
        except Stopped as exc:
            self.record["stopped"], self.record["stop_reason"] = True, str(exc)
            code = EXIT_STOPPED
        finally:
            self.record["exit_code"] = code
            self.record["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
            self._write()
            if in_main:
                signal.signal(signal.SIGINT, previous)
            self.robot.close()
            self.env.close()
        return code

    def _on_sigint(self, signum: int, frame: FrameType | None) -> None:
        self.interrupted = True
        self.robot.stop()

    def _check_stop(self) -> None:
        if self.interrupted:
            raise Stopped("stopped by SIGINT")

    def _write(self) -> None:
        (self.out / "record.json").write_text(json.dumps(self.record, indent=1, default=_json_default))

    def _show(self, text: str) -> None:
        print(text, file=self.stdout, flush=True)

    def _ask(self, text: str) -> str:
        print(f"{text} [y/n/q] ", end="", file=self.stdout, flush=True)
        line = self.stdin.readline()
        if not line:
            return "q"
        return line.strip().lower()[:1] or "n"

    # -- episodes -----------------------------------------------------------------------------------------------
    def _episode(self, ep: int) -> None:
        seed = self.opts.seed + ep
        obs, _ = self.env.reset(seed=seed)
        if float(np.max(np.abs(self.robot.joints() - self.home))) > 1e-3:
            if isinstance(self.robot, SimRobot):
                self.robot.set_joints(self.home)  # a fresh simulated cell
            else:
                raise Stopped(f"expected the robot at home before episode {ep}, got {self.robot.joints().tolist()}")
        self.robot.grip(False)
        self._sync_state()
        n = self.case.actions_of(self.env_kwargs)
        if self.opts.actions is not None:
            n = min(n, self.opts.actions)
        entry: dict[str, Any] = {"episode": ep, "seed": seed, "actions": [], "start": self._sense({})}
        self.record["episodes"].append(entry)
        try:
            for k in range(n):
                self._check_stop()
                if self.policy is None:
                    action = np.asarray(self.env.action_space.sample(), dtype=np.float64)
                else:
                    action, _ = self.policy.predict(obs, deterministic=self.opts.deterministic)
                    action = np.asarray(action, dtype=np.float64)
                step: dict[str, Any] = {"index": k, "action": np.round(action, 6).tolist()}
                entry["actions"].append(step)
                try:
                    obs = self._action(action, step, obs)
                finally:
                    self._write()
                self._show(self._summary_line(ep, k, step))
                if step.get("ended"):
                    raise Stopped(f"episode {ep} action {k}: {step['ended']}")
        finally:
            if self.case.name == "b":
                entry["export"] = self._export(ep)

    def _action(self, action: np.ndarray, step: dict[str, Any], obs: Any) -> Any:
        """One action: plan, check, confirm, execute, act, sense; returns the next observation."""
        plan = self.scene_backend.call("plan", {"action": action.tolist()})
        step["p1"] = plan.get("collision")
        step["plan"] = {k: plan.get(k) for k in ("planner", "direct", "solved", "iterations", "waypoints", "seconds")}
        step["plan"]["path"] = _rounded(plan.get("path") or [])
        step["motions"] = []
        if self.case.name == "b":
            step["ik"] = plan.get("ik")
        if not plan.get("solved"):
            step["status"] = "unreachable" if step["p1"] in ("none", None) else "invalid"
            return self._act(action, step, obs)  # the scene answers it as in training: nothing moves
        path = np.asarray(plan["path"], dtype=np.float64)
        motions = self._motions_before(path)
        for name, traj, _ in motions:  # every motion of the action is checked before the first one starts
            try:
                check_trajectory(traj, time_trajectory(traj, self.opts.speed, self.limits), self.limits)
            except SafetyError as exc:
                step["status"], step["refused"] = "refused", f"{name}: {exc}"
                self._show(f"refused before any motion: {name}: {exc}")
                return obs
        if self.opts.dry_run:
            step["status"] = "dry_run"
            step["motions"] = [{"name": n, "waypoints": len(t), "moved": False} for n, t, _ in motions]
            return self._act(action, step, obs, dry=True)
        if self.confirm:
            answer = self._ask(f"action {step['index']}: {', '.join(n for n, _, _ in motions)} "
                               f"({sum(len(t) for _, t, _ in motions)} way points, speed {self.opts.speed})?")
            if answer == "q":
                step["status"] = "stopped_by_operator"
                raise Stopped("the operator stopped the run")
            if answer != "y":
                step["status"] = "skipped"
                return obs
        for name, traj, grip_after in motions:
            if not self._move(step, name, traj):
                return obs
            if grip_after is not None:
                self.robot.grip(grip_after)
        return self._act(action, step, obs)

    def _motions_before(self, path: np.ndarray) -> list[tuple[str, np.ndarray, bool | None]]:
        """The motions of an action before its act: (name, trajectory, grip after it or None)."""
        if self.case.name == "b":
            return [("approach", path, None)]
        pick = self.home.copy()
        spec = self.cell_spec
        tcp = dh_fk(self.home, tcp_offset=self.tcp_offset)
        tcp[2, 3] -= PICK_DEPTH_M
        q_pick = ik_nearest(tcp, self.tcp_offset, self.home, spec.planning_lower, spec.planning_upper)
        if q_pick is not None:
            pick = q_pick
        return [("pick_down", np.stack([self.home, pick]), True), ("pick_up", np.stack([pick, self.home]), None),
                ("approach", path, False)]

    def _move(self, step: dict[str, Any], name: str, traj: np.ndarray) -> bool:
        """Execute one motion; False (and ``step["ended"]``) when it did not complete."""
        self._check_stop()
        res: ExecutionResult = self.robot.execute(traj, self.opts.speed)
        summary = {"name": name, **res.summary()}
        summary.pop("images")
        step["motions"].append(summary)
        if res.completed:
            return True
        step["status"] = "refused" if res.refused else "stopped"
        step["ended"] = f"{name}: {res.reason}"
        self._check_stop()
        return False

    def _act(self, action: np.ndarray, step: dict[str, Any], obs: Any, dry: bool = False) -> Any:
        """The scene's act (the state advances), then the rest of the action's motion and the sensing."""
        before = self._segments() if self.case.name == "b" else 0
        obs, _, _, _, info = self.env.step(action)
        step.setdefault("status", "executed")
        if self.case.name == "a":
            step["dropped"], step["stuck"] = bool(info.get("dropped", False)), bool(info.get("stuck", False))
            self._sync_state()
            if step["status"] == "executed":
                back = np.asarray(step["plan"]["path"], dtype=np.float64)[::-1]
                self._move(step, "return", back)
        else:
            printed = self._segments() > before
            step["printed"] = printed
            if printed:
                self._print(step, dry)
            self._sync_state()
            if step["status"] == "executed" and not step.get("ended"):
                self._return_b(step)
        step["sensed"] = self._sense(info)
        if self.opts.images:
            step["image"] = self._image(f"ep{len(self.record['episodes']) - 1:03d}_action_{step['index']:03d}")
        return obs

    # -- case B -------------------------------------------------------------------------------------------------
    def _segments(self) -> int:
        return int(self.scene_backend.call("state", {}).get("segment_count", 0))

    def _print(self, step: dict[str, Any], dry: bool) -> None:
        tp = self.scene_backend.call("toolpath", {"index": -1})
        positions = np.asarray(tp["positions"], dtype=np.float64)
        rot = _quat_matrix(np.asarray(tp["quaternion"], dtype=np.float64))
        step["toolpath"] = {k: tp.get(k) for k in ("waypoints", "length_m", "layers", "print_time_s",
                                                     "extrude_length_m")}
        step["toolpath"]["extruding"] = int(np.count_nonzero(np.asarray(tp.get("extrude", []), dtype=bool)))
        ref = self.robot.joints() if not dry else np.asarray(step["plan"]["path"][-1], dtype=np.float64)
        qs = [ref]
        for i, pos in enumerate(positions):
            tcp = np.eye(4)
            tcp[:3, :3], tcp[:3, 3] = rot, pos
            q = ik_nearest(tcp, self.tcp_offset, qs[-1], self.cell_spec.planning_lower, self.cell_spec.planning_upper)
            if q is None:
                step["status"], step["ended"] = "refused", f"print: no IK solution for tool path way point {i}"
                return
            qs.append(q)
        lift = self._lifted(qs[-1])
        if lift is None:
            step["status"], step["ended"] = "refused", "print: no IK solution to lift the nozzle off the segment"
            return
        qs.append(lift)  # off the fresh segment before it becomes an obstacle
        traj = np.stack(qs)
        step["toolpath"]["joint_path"] = _rounded(traj)
        if dry:
            step["motions"].append({"name": "print", "waypoints": len(traj), "moved": False})
            return
        try:
            check_trajectory(traj, time_trajectory(traj, self.opts.speed, self.limits), self.limits)
        except SafetyError as exc:
            step["status"], step["ended"] = "refused", f"print: {exc}"
            return
        # the nozzle prints the segment the scene just added: the state without it is the obstacle meanwhile
        self._move(step, "print", traj)

    def _lifted(self, q: np.ndarray) -> np.ndarray | None:
        """The joints with the TCP of ``q`` raised by :data:`LIFT_M` (None: no IK solution)."""
        tcp = dh_fk(q, tcp_offset=self.tcp_offset)
        tcp[2, 3] += LIFT_M
        spec = self.cell_spec
        return ik_nearest(tcp, self.tcp_offset, q, spec.planning_lower, spec.planning_upper)

    def _return_b(self, step: dict[str, Any]) -> None:
        """Up by :data:`LIFT_M` (after a print the print motion ends there), then a path home planned in the scene's
        cell (with the printed state)."""
        q = self.robot.joints()
        if not step.get("printed"):
            q_lift = self._lifted(q)
            if q_lift is None:
                step["ended"] = "return: no IK solution to lift the nozzle"
                return
            if not self._move(step, "lift", np.stack([q, q_lift])):
                return
            q = q_lift
        spec = self.cell_spec
        scene = self.scene_backend.scene
        plan = plan_from_home(scene.cfg, self.home, q, spec.planning_lower, spec.planning_upper,
                              scene.pcell.cell.is_valid, self.opts.seed * 7919 + step["index"], keep_path=True)
        if not plan["solved"]:
            step["ended"] = "return: no path home from the lifted pose"
            return
        self._move(step, "return", np.asarray(plan["path"], dtype=np.float64)[::-1])

    def _export(self, ep: int) -> str | None:
        try:
            name = self.scene_backend.call("export", {"format": "glb"})["file"]
        except Exception as exc:  # an empty field has nothing to export: the record says so
            logger.warning("episode %d: no GLB export (%s)", ep, exc)
            return None
        dest = self.out / f"episode_{ep:03d}.glb"
        shutil.copyfile(self.session_dir / name, dest)
        return str(dest)

    # -- sensing ------------------------------------------------------------------------------------------------
    def _sync_state(self) -> None:
        """The built state (the scene's, as sensed) to the robot backend as its obstacles."""
        if self.case.name == "a":
            state = self.scene_backend.call("state", {})
            b = self.scene_backend.scene.cfg.block_size
            size = (float(b[0]), float(b[1]), float(b[2]))
            self.robot.update_state(boxes=[(size, list(pose)) for pose in state["blocks"]])
        else:
            mesh = self.scene_backend.call("state_mesh", {})
            self.robot.update_state(mesh=(np.asarray(mesh["vertices"], float).reshape(-1, 3),
                                          np.asarray(mesh["faces"], int).reshape(-1, 3)))

    def _sense(self, info: dict[str, Any]) -> dict[str, Any]:
        state = self.scene_backend.call("state", {})
        if self.case.name == "a":
            return {"stack_blocks": state.get("stack_blocks"), "tower_height": state.get("tower_height"),
                    "block_count": state.get("block_count")}
        return {"height": state.get("height_after"), "covered_area": state.get("covered_area_after"),
                "segment_count": state.get("segment_count")}

    def _image(self, stem: str) -> str | None:
        render = getattr(self.robot, "render", None)
        dest = self.out / "images" / f"{stem}.png"
        if render is not None:
            return str(render(dest))
        w, h = self.opts.image_size
        name = self.scene_backend.call("screenshot", {"width": w, "height": h})["file"]
        shutil.copyfile(self.session_dir / name, dest)
        return str(dest)

    @staticmethod
    def _summary_line(ep: int, k: int, step: dict[str, Any]) -> str:
        plan = step.get("plan", {})
        moved = ", ".join(f"{m['name']} {m.get('waypoints', 0)}wp"
                          + (f" {m['duration_s']:.2f}s" if "duration_s" in m else "") for m in step.get("motions", []))
        return (f"episode {ep} action {k}: {step.get('status')} (P1 {step.get('p1')}, plan "
                f"{plan.get('waypoints', 0)} way points{', direct' if plan.get('direct') else ''}) "
                f"motions: {moved or '-'}; sensed {step.get('sensed')}")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f"not JSON-able: {type(value).__name__}")


def execute(opts: ExecuteOptions, robot: RobotBackend | None = None, *, stdin: TextIO | None = None,
            stdout: TextIO | None = None) -> int:
    """Run ``opts`` (module doc); returns the exit status (0, or 130 after a stop)."""
    return Executor(opts, robot, stdin=stdin, stdout=stdout).run()
