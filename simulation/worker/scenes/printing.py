"""``printing``: case study B -- a UR10 with a print head prints cuboid segments onto a growing structure.

One ``act`` answers one action (7 values in [-1, 1], see :mod:`simulation.sim.printing_cell` for the ``joints``
and ``pose`` modes; values outside are clipped and ``clipped`` says so). In order:

1. P1: the pose's collision class by mesh intersection, first hit of ``self`` / ``table`` / ``walls_ceiling`` /
   ``state`` (the structure is a triangle mesh obstacle); a collision ends the action.
2. P2: a joint-space path from home (BiTRRT by default; the straight segment when it is free); none:
   ``reachable`` False. In pose mode an IK without a solution within the limits is unreachable too (``ik``).
3. Printability of the candidate (a ``segment_size`` cuboid centred at the TCP, turned by the 7th value) on the
   support (:mod:`geometry_service.lib.printability`), the missing-corner segment, its tool path
   (:mod:`geometry_service.lib.toolpath`; printable without a path: ``toolpath_failed``, nothing prints), and
   with ``tool_clearance`` the print tool swept along that path against the state and the table
   (:mod:`simulation.sim.tool_sweep`, ``tool_sweep`` in the reply): a path it cannot follow is
   ``toolpath_failed`` too, as the robot would run into what is there.
4. Union into the structure, deformation (:mod:`simulation.sim.structure`, :mod:`simulation.sim.deformation`).
5. Measures (height and covered area before/after and their gains, displacements, TCP-state distance, tilt,
   highest point; what was built as structures -- segments on the initial blocks or on the table, printed volume
   inside and outside the play field, the tallest connected structure on the field, each block's structure's top:
   :mod:`simulation.sim.components`), the SDF of the structure over the play volume and its encoding
   (``encoder``).

The reply carries every stage's time in ``time_s`` (``state_mesh``: the last print's mesh put into the cell's
collision world, which a worker does in :meth:`PrintingScene.after_reply` once that print's reply is sent, so 0
there; in-process, without ``after_reply``, the next use of the cell does it). ``snapshot`` keeps the whole state
in the worker and ``restore`` returns to it, so that a planner can try actions on the true model and come back
(issue 35).
Reward is the client's business (``agent.rewards_printing``).
The scene runs in-process too: ``PrintingScene(PrintingConfig(), session_dir)``.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from geometry_service.lib import Candidate, PrintParams, evaluate, plan
from geometry_service.lib.candidate import tilt_of
from geometry_service.lib.colours import ramp
from geometry_service.lib.mesh import box, from_manifold
from services.errors import InvalidInput
from simulation.planning.home import plan_from_home
from simulation.sim.components import Contacts
from simulation.sim.printing_cell import PrintCell
from simulation.sim.render import framing, render_rgb, save_png
from simulation.sim.render_legend import draw_colour_bar
from simulation.sim.structure import Structure
from simulation.sim.structure_fe import QUANTITIES, fe_measures, segment_values, structure_analysis
from simulation.state.grid import StateSDF, play_volume_grid, state_sdf
from simulation.worker.scenes.base import NoArgs, Scene, SceneConfig, command
from simulation.worker.scenes.printing_spec import (  # re-exported: the models live in the spec
    SPEC,
    ActArgs,
    ExportArgs,
    PoseArgs,
    PrintingConfig,
    ResetArgs,
    RestoreArgs,
    ScreenshotArgs,
    ToolpathArgs,
)
from simulation.worker.scenes.spec import FileFolders

log = logging.getLogger(__name__)

#: screenshot colours: the initial blocks, the printed segments (as they are now, deformed), and the state's mesh
#: as P1 and P2 see it (:meth:`simulation.sim.printing_cell.PrintCell.set_state_mesh`)
BLOCK_RGBA = (0.45, 0.55, 0.7, 1.0)
SEGMENT_RGBA = (0.93, 0.55, 0.25, 1.0)
STATE_RGBA = (0.93, 0.55, 0.25, 1.0)
#: snapshots a worker holds (``snapshot``); the oldest beyond are forgotten
MAX_SNAPSHOTS = 256

__all__ = ["ActArgs", "ExportArgs", "PoseArgs", "PrintingConfig", "PrintingScene", "ResetArgs", "ScreenshotArgs",
           "ToolpathArgs"]


class PrintingScene(Scene):
    spec = SPEC

    def __init__(self, config: SceneConfig, session_dir: Path) -> None:
        super().__init__(config, Path(session_dir))
        assert isinstance(config, PrintingConfig)
        self.cfg = config
        self.params = PrintParams()
        self._pcell = PrintCell(config)
        #: the structure's mesh is set in the collision world when the cell is next used (:attr:`pcell`): a printed
        #: act's reply does not wait for it (the worker sets it in :meth:`after_reply`)
        self._state_mesh_pending = False
        self.grid = play_volume_grid(config)
        self.encoder: Any = None
        if config.encoder != "none":  # torch loads only with an encoder that needs it
            from simulation.state.encoders import make_encoder

            # a name resolves in the shipped weights; the manager sends the path it resolved (issue 33)
            named = config.resolve_files(FileFolders(), trusted=True).encoder_weights
            weights = None if named is None else Path(named)
            self.encoder = make_encoder(config.encoder, config.sdf_shape, weights, grid_bounds=self.grid.bounds)
        # updated where the mesh changed; only the band where the encoder reads a truncated SDF (issue 34)
        self._state_sdf = StateSDF(self.grid, None if self.encoder is None else self.encoder.truncation)
        self.seed = 0
        self.actions = 0
        self.shots = 0
        self.structure = Structure.start(np.random.default_rng(0), config)
        self.contacts = self._contacts()
        self._before: dict[str, Any] = {}
        self._obs: dict[str, Any] | None = None
        self._last_q = np.asarray(self.pcell.spec.home)
        self._rendered = False
        self._snapshots: dict[int, _Snapshot] = {}
        self._snapshot_id = 0
        # an act before the first reset acts on the seed-0 start, measured and observed like any other
        self._pcell.set_state_mesh(*self.structure.mesh())
        self._measure()
        self._observe()

    # ------------------------------------------------------------------ commands (their docs: the spec)
    @command(ResetArgs)
    def reset(self, args: ResetArgs) -> dict[str, Any]:
        self.seed = args.seed if args.seed is not None else int(np.random.default_rng().integers(2**31))
        self.actions = 0
        self.structure = Structure.start(np.random.default_rng(self.seed), self.cfg)
        self.contacts = self._contacts()
        self._state_mesh_pending = False  # a print's mesh the cell did not take yet: the new episode's instead
        self._pcell.set_state_mesh(*self.structure.mesh())
        self._last_q = np.asarray(self._pcell.spec.home)
        out = self._measure()
        out["observation"] = self._observe()
        out["blocks"] = [{"size": list(b.size), "position": b.frame[:3, 3].tolist(),
                          "yaw": math.atan2(b.frame[1, 0], b.frame[0, 0])} for b in self.structure.blocks]
        return out

    @command(ActArgs)
    def act(self, args: ActArgs) -> dict[str, Any]:
        if len(self.structure.segments) >= self.cfg.max_segments:
            raise InvalidInput(f"expected at most {self.cfg.max_segments} segments (max_segments) before a reset, "
                               f"got {len(self.structure.segments)} and one more action")
        t_start = time.perf_counter()
        _ = self.pcell  # the last print's mesh into the cell, where the worker did not do it after its reply
        t = [time.perf_counter()]
        raw = np.asarray(args.action, dtype=np.float64)
        a = np.clip(raw, -1.0, 1.0)
        self.actions += 1
        pose = self.pcell.resolve(a)
        t.append(time.perf_counter())
        before = self._before
        tcp_pos, tcp_quat = pose.position, pose.quaternion
        info: dict[str, Any] = {
            "action": a.tolist(), "clipped": bool(np.any(a != raw)), "ik": pose.joints is not None,
            "joints": None if pose.joints is None else pose.joints.tolist(),
            "tcp_pose": {"position": tcp_pos.tolist(), "quaternion": tcp_quat.tolist()},
            "tcp_tilt": tilt_of(tcp_quat), "rotation": pose.rotation,
            "collision": "none", "collision_hits": [], "reachable": False, "plan": {"solved": False},
            "printable": False, "printability_ratio": 0.0, "printability_reason": "not_evaluated",
            "toolpath_failed": False, "toolpath": None, "tool_sweep": None, "segment_volume": 0.0,
            "segment_size": list(self.cfg.segment_size),
            "tcp_state_distance": self.structure.distance(tcp_pos),
        }
        stages = dict.fromkeys(("state_mesh", "ik", "check", "planning", "printability", "toolpath", "sweep", "union",
                                "measure", "sdf", "encode"), 0.0)
        stages["state_mesh"], stages["ik"] = t[0] - t_start, t[1] - t[0]
        if pose.joints is not None:
            self._last_q = pose.joints
            t0 = time.perf_counter()
            check = self.pcell.check(pose.joints)
            info["collision"], info["collision_hits"] = check.cls, list(check.hits)
            stages["check"] = time.perf_counter() - t0
            if check.free:
                t0 = time.perf_counter()
                info["plan"] = self._plan(pose.joints)
                info["reachable"] = bool(info["plan"]["solved"])
                stages["planning"] = time.perf_counter() - t0
        printed = False
        if info["reachable"]:
            printed = self._print(pose, info, stages, args.waypoints)
        t0 = time.perf_counter()
        after = self._measure() if printed else dict(before)
        stages["measure"] = time.perf_counter() - t0
        if printed:
            self._state_mesh_pending = True  # the cell's state body follows before its next use (pcell)
            info["observation"] = self._observe(stages)
        else:
            info["observation"] = self._obs
            info.update({k: before.get(k, 0.0) for k in ("displacement_mean", "displacement_max",
                                                         "displacement_angle_max")})
        for key in ("height", "covered_area"):
            info[f"{key}_before"] = before[f"{key}_after"]
            info[f"{key}_gain"] = after[f"{key}_after"] - before[f"{key}_after"]
        info.update(after)
        if not printed:  # the measures repeat the last print's: this act printed nothing, so nothing of it lies out
            info["segment_outside_share"] = 0.0
        stages["total"] = time.perf_counter() - t_start
        info["time_s"] = stages
        if self.cfg.screenshots:
            info["screenshot"] = self._screenshot(*self.cfg.screenshot_size, f"act_{self.actions:05d}",
                                                  colour_by=self.cfg.screenshot_colour_by)
        return info

    @command(PoseArgs)
    def collision_check(self, args: PoseArgs) -> dict[str, Any]:
        pose = self.pcell.resolve(np.clip(np.asarray(args.action), -1, 1))
        if pose.joints is None:
            return {"ik": False, "collision": None, "collision_hits": [], "joints": None}
        res = self.pcell.check(pose.joints)
        return {"ik": True, "collision": res.cls, "collision_hits": list(res.hits), "joints": pose.joints.tolist()}

    @command(PoseArgs)
    def plan(self, args: PoseArgs) -> dict[str, Any]:
        pose = self.pcell.resolve(np.clip(np.asarray(args.action), -1, 1))
        if pose.joints is None:
            return {"ik": False, "collision": None, "solved": False, "path": []}
        res = self.pcell.check(pose.joints)
        if not res.free:
            return {"ik": True, "collision": res.cls, "solved": False, "path": []}
        out = self._plan(pose.joints, keep_path=True)
        out.update(ik=True, collision="none")
        return out

    @command(NoArgs)
    def state(self, args: NoArgs) -> dict[str, Any]:
        out = dict(self._before)
        s = self.structure
        out["blocks"] = [{"size": list(b.size), "frame": b.frame.tolist()} for b in s.blocks]
        out["segments"] = [{"layer_frame": g.layer_frame.tolist(), "size": g.size.tolist(),
                            "displacement": g.displacement, "angle": g.angle,
                            "volume": float(g.now.volume())} for g in s.segments]
        out["play_volume"] = self.grid.bounds.tolist()
        out["home"] = list(self.pcell.spec.home)
        out["encoder"] = None if self.encoder is None else self.encoder.describe()
        return out

    @command(NoArgs)
    def state_mesh(self, args: NoArgs) -> dict[str, Any]:
        v, f = self.structure.mesh()
        return {"vertices": v.tolist(), "faces": f.tolist()}

    @command(ToolpathArgs)
    def toolpath(self, args: ToolpathArgs) -> dict[str, Any]:
        segs = self.structure.segments
        if not -len(segs) <= args.index < len(segs):
            raise InvalidInput(f"expected a segment index within [{-len(segs)}, {len(segs) - 1}], got {args.index}")
        out = _toolpath_dict(segs[args.index].toolpath, waypoints=True)
        assert out is not None  # every printed segment has its path
        return out

    @command(NoArgs)
    def sdf(self, args: NoArgs) -> dict[str, Any]:
        import base64

        # the SDF itself: computed whole where the observation's is truncated
        sdf = self._sdf() if self._state_sdf.truncation is None else state_sdf(*self.structure.mesh(), self.grid)
        grid = sdf.astype("<f2")
        return {"shape": list(grid.shape), "dtype": "float16", "bounds": self.grid.bounds.tolist(),
                "base64": base64.b64encode(grid.tobytes()).decode()}

    @command(ExportArgs)
    def export(self, args: ExportArgs) -> dict[str, Any]:
        from geometry_service.lib.export import PathData, export

        mesh = None if self.structure.empty else self.structure.mesh()
        path = None
        paths = [g.toolpath for g in self.structure.segments if g.toolpath is not None] if args.toolpaths else []
        if paths:
            path = PathData(np.vstack([tp.positions for tp in paths]),
                            np.concatenate([tp.extrude for tp in paths]),
                            np.concatenate([tp.layer for tp in paths]),
                            paths[-1].quaternion)
        if mesh is None and path is None:
            raise InvalidInput("expected a structure or a tool path to export, got an empty play field")
        colours = None
        if args.colour_by != "none":
            colours = self._fe_colours(mesh, args.colour_by)
        data, media = export(args.format, mesh, path, colours=colours)
        self.shots += 1
        name = f"state_{self.shots:05d}.{args.format}"
        self.session_dir.mkdir(parents=True, exist_ok=True)
        (self.session_dir / name).write_bytes(data)
        return {"file": name, "bytes": len(data), "media_type": media}

    def _fe_colours(self, mesh: tuple[np.ndarray, np.ndarray] | None, quantity: str) -> Any:
        """The FE result ``quantity`` (displacement, m, or von_mises, Pa) at the state mesh's vertices."""
        from geometry_service.lib.colours import VertexValues

        if mesh is None:
            raise InvalidInput(f"expected a structure to colour by {quantity}, got an empty play field")
        if self.structure.material.rigid:
            raise InvalidInput(f"expected a material that deforms to colour by {quantity}, got rigid")
        a = structure_analysis(self.structure, self.cfg.fe_spacing)
        if quantity == "displacement":
            return VertexValues("displacement", "m", np.linalg.norm(a.displacement_at(mesh[0]), axis=1))
        return VertexValues("von Mises stress", "Pa", a.von_mises_at(mesh[0]))

    @command(NoArgs)
    def snapshot(self, args: NoArgs) -> dict[str, Any]:
        self._snapshot_id += 1
        self._snapshots[self._snapshot_id] = _Snapshot.take(self)
        while len(self._snapshots) > MAX_SNAPSHOTS:
            del self._snapshots[min(self._snapshots)]
        return {"snapshot": self._snapshot_id, "held": len(self._snapshots)}

    @command(RestoreArgs)
    def restore(self, args: RestoreArgs) -> dict[str, Any]:
        snap = self._snapshots.get(args.snapshot)
        if snap is None:
            raise InvalidInput(f"expected a snapshot id this worker holds ({sorted(self._snapshots)[-5:]} the "
                               f"latest), got {args.snapshot}")
        if args.drop:
            del self._snapshots[args.snapshot]
        snap.put(self)
        out = dict(self._before)
        out["observation"] = self._obs
        out["actions"] = self.actions
        return out

    @command(ScreenshotArgs)
    def screenshot(self, args: ScreenshotArgs) -> dict[str, Any]:
        self.shots += 1
        name = self._screenshot(args.width, args.height, f"shot_{self.shots:05d}", at_home=args.arm == "home",
                                colour_by=args.colour_by)
        return {"file": name, "width": args.width, "height": args.height}

    @property
    def pcell(self) -> PrintCell:
        """The cell (P1, P2, the tool sweep, the renderer), its state body the structure's mesh as it is now."""
        if self._state_mesh_pending:
            self._state_mesh_pending = False
            self._pcell.set_state_mesh(*self.structure.mesh())
        return self._pcell

    def after_reply(self) -> None:
        """The cell's state body after a print, set while the reply travels (issue 34) instead of at the next use.
        (Not the support's union, which manifold3d evaluates lazily inside the next printability's boolean:
        evaluated on its own beforehand, the segment's volume came out different in the last digits.)"""
        _ = self.pcell

    # ------------------------------------------------------------------ steps
    def _plan(self, q: np.ndarray, *, keep_path: bool = False) -> dict[str, Any]:
        s = self.pcell.spec
        return plan_from_home(self.cfg, np.asarray(s.home), q, s.planning_lower, s.planning_upper,
                              self.pcell.cell.is_valid, self.seed * 1_000_003 + self.actions, keep_path=keep_path)

    def _print(self, pose: Any, info: dict[str, Any], stages: dict[str, float], waypoints: bool) -> bool:
        """Printability, tool path, union and deformation of a reachable pose; True when a segment printed."""
        t0 = time.perf_counter()
        cand = Candidate.at(pose.position, pose.quaternion, pose.rotation, self.cfg.segment_size)
        result = evaluate(self.structure.support(), cand, self.params)
        info["printable"], info["printability_ratio"] = result.printable, result.ratio
        info["printability_reason"] = result.reason
        stages["printability"] = time.perf_counter() - t0
        if not result.printable:
            return False
        t0 = time.perf_counter()
        try:
            path = plan(result, self.params)
        except InvalidInput as exc:
            log.info("printable candidate without a tool path: %s", exc)
            info["printable"], info["toolpath_failed"] = False, True
            stages["toolpath"] = time.perf_counter() - t0
            return False
        stages["toolpath"] = time.perf_counter() - t0
        if self.cfg.tool_clearance:
            t0 = time.perf_counter()
            sweep = self.pcell.sweep(path)
            info["tool_sweep"] = sweep.as_dict()
            stages["sweep"] = time.perf_counter() - t0
            if not sweep.clear:
                log.info("the print tool meets the %s along the tool path (way point %d, %.1f mm deep)", sweep.hit,
                         sweep.waypoint, 1000 * sweep.depth)
                info["printable"], info["toolpath_failed"] = False, True
                return False
        info["toolpath"] = _toolpath_dict(path, waypoints)
        info["segment_volume"] = result.segment_volume
        t0 = time.perf_counter()
        info.update(self.structure.add(result, path))
        segs = self.structure.segments
        self.contacts.add_segment(segs[-1].now, [g.now for g in segs[:-1]])
        stages["union"] = time.perf_counter() - t0
        return True

    def _contacts(self) -> Contacts:
        """The contacts of this episode's initial blocks (:mod:`simulation.sim.components`)."""
        return Contacts.start([box(b.size, b.frame) for b in self.structure.blocks], self.cfg.field_center,
                              self.cfg.field_size)

    def _measure(self) -> dict[str, Any]:
        m = self.structure.measures()
        out = {"height_after": m.height, "covered_area_after": m.covered_area, "highest_point": list(m.highest_point),
               "segment_count": len(self.structure.segments), "volume": m.volume,
               "block_count": len(self.structure.blocks)}
        segs = self.structure.segments
        disp = [g.displacement for g in segs] or [0.0]
        out.update(displacement_mean=float(np.mean(disp)), displacement_max=float(np.max(disp)),
                   displacement_angle_max=float(max([g.angle for g in segs] or [0.0])))
        out.update(self.contacts.measures([g.now for g in segs]).as_dict())
        if self.cfg.fe_analysis:  # on reset and printed acts only: an act that prints nothing repeats these
            out.update(fe_measures(self.structure, self.cfg.fe_spacing))
        self._before = out
        return dict(out)

    def _sdf(self) -> np.ndarray:
        return self._state_sdf(*self.structure.mesh())

    def _observe(self, stages: dict[str, float] | None = None) -> dict[str, Any] | None:
        if self.encoder is None:
            self._obs = None
            return None
        t0 = time.perf_counter()
        if self.encoder.needs_sdf:
            grid = self._sdf()
            t1 = time.perf_counter()
            z = self.encoder.encode(grid)
        else:  # it reads the mesh: no SDF (stage "sdf" 0)
            t1 = t0
            z = self.encoder.encode_mesh(*self.structure.mesh())
        self._obs = self.encoder.to_wire(z)
        if stages is not None:
            stages["sdf"], stages["encode"] = t1 - t0, time.perf_counter() - t1
        return self._obs

    def _screenshot(self, width: int, height: int, stem: str, at_home: bool = False, colour_by: str = "none") -> str:
        c = self.pcell.cell
        if not self._rendered:  # the collision-only table gets a visual twin once, 2 mm below the structure's base
            s = self.pcell.spec
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[s.table_size[0] / 2, s.table_size[1] / 2, 0.01],
                                      rgbaColor=(0.8, 0.8, 0.78, 1), physicsClientId=c.client)
            p.createMultiBody(0.0, -1, vis, [s.table_center[0], s.table_center[1], -0.012], physicsClientId=c.client)
            self._rendered = True
        c.set_joints(np.asarray(self.pcell.spec.home) if at_home else self._last_q)
        (fx, fy), (sx, sy) = self.cfg.field_center, self.cfg.field_size
        lo, hi = np.array([fx - sx / 2, fy - sy / 2, 0.0]), np.array([fx + sx / 2, fy + sy / 2, 0.25])
        if not self.structure.empty:  # frame the whole structure: a tall column stays in the picture
            b_lo, b_hi = np.asarray(self.structure.solid.bounding_box()).reshape(2, 3)
            lo, hi = np.minimum(lo, b_lo), np.maximum(hi, b_hi)
        cam = framing(lo, hi, direction=(-0.95, -0.85, 0.68), min_distance=1.45)
        seg_rgba = None
        if colour_by != "none" and self.structure.segments and not self.structure.material.rigid:
            values = segment_values(self.structure, colour_by, self.cfg.fe_spacing)
            v_hi = float(values.max())
            seg_rgba = [tuple(float(x) / 255 for x in c) for c in ramp(values, 0.0, v_hi)]
        with self._coloured_parts(c.client, c.dynamic_bodies, seg_rgba):
            rgb = render_rgb(c.client, cam, width, height)
        if seg_rgba is not None:
            label, unit = QUANTITIES[colour_by]
            rgb = draw_colour_bar(rgb, 0.0, v_hi, f"{label} ({unit}), FE")
        path = save_png(rgb, self.session_dir / f"{stem}.png")
        return path.name

    @contextmanager
    def _coloured_parts(self, client: int, state_bodies: tuple[int, ...],
                        segment_rgba: list[tuple[float, ...]] | None = None) -> Iterator[None]:
        """For a screenshot: the initial blocks in blue-grey and the printed segments in orange (or in
        ``segment_rgba``, one each), each its own visual-only body, in place of the state's one-colour mesh (hidden
        meanwhile)."""
        made: list[int] = []
        try:
            for body in state_bodies:
                p.changeVisualShape(body, -1, rgbaColor=(0, 0, 0, 0), physicsClientId=client)
            parts: list[tuple[Any, tuple[float, ...]]] = [(box(b.size, b.frame), BLOCK_RGBA)
                                                          for b in self.structure.blocks]
            colours = segment_rgba or [SEGMENT_RGBA] * len(self.structure.segments)
            parts += [(s.now, rgba) for s, rgba in zip(self.structure.segments, colours, strict=True)]
            for solid, rgba in parts:
                v, f = from_manifold(solid)
                if len(f) == 0:
                    continue
                vis = p.createVisualShape(p.GEOM_MESH, vertices=v.tolist(), indices=f.reshape(-1).tolist(),
                                          rgbaColor=list(rgba), physicsClientId=client)
                made.append(p.createMultiBody(0.0, -1, vis, [0, 0, 0], physicsClientId=client))
            yield
        finally:
            for body in made:
                p.removeBody(body, physicsClientId=client)
            for body in state_bodies:
                p.changeVisualShape(body, -1, rgbaColor=STATE_RGBA, physicsClientId=client)

    def check_health(self) -> str | None:
        if not self.structure.empty:
            lo, hi = np.asarray(self.structure.solid.bounding_box()).reshape(2, 3)
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                return "the structure's bounds are not finite"
            if lo[2] < -0.1 or hi[2] > 3.0:
                return f"the structure left the cell: z from {lo[2]:.3f} to {hi[2]:.3f} m"
        return None

    def close(self) -> None:
        self._pcell.close()


@dataclasses.dataclass(frozen=True)
class _Snapshot:
    """What ``restore`` puts back. The solids (manifold3d, immutable) are shared; what an act changes in place (the
    segment list and each segment's pose, the cluster system's particles, the contacts' union-find) is copied."""

    structure: Structure
    contacts: Contacts
    before: dict[str, Any]
    obs: dict[str, Any] | None
    last_q: np.ndarray
    actions: int
    seed: int

    @classmethod
    def take(cls, scene: PrintingScene) -> _Snapshot:
        return cls(_copy_structure(scene.structure), _copy_contacts(scene.contacts), copy.deepcopy(scene._before),
                   copy.deepcopy(scene._obs), np.array(scene._last_q, copy=True), scene.actions, scene.seed)

    def put(self, scene: PrintingScene) -> None:
        scene.structure, scene.contacts = _copy_structure(self.structure), _copy_contacts(self.contacts)
        scene._before, scene._obs = copy.deepcopy(self.before), copy.deepcopy(self.obs)
        scene._last_q, scene.actions, scene.seed = np.array(self.last_q, copy=True), self.actions, self.seed
        scene._state_mesh_pending = True  # the collision world's state body, rebuilt
        scene.pcell.cell.set_joints(scene._last_q)


def _copy_structure(s: Structure) -> Structure:
    return dataclasses.replace(s, blocks=list(s.blocks), system=copy.deepcopy(s.system),
                               segments=[dataclasses.replace(g) for g in s.segments])


def _copy_contacts(c: Contacts) -> Contacts:
    return dataclasses.replace(c, solids=list(c.solids), boxes=list(c.boxes), parent=list(c.parent),
                               inside=list(c.inside), outside=list(c.outside))


def _toolpath_dict(path: Any, waypoints: bool) -> dict[str, Any] | None:
    if path is None:
        return None
    out = {"waypoints": len(path.positions), "length_m": float(path.path_length), "layers": int(path.layer_count),
           "print_time_s": float(path.print_time), "extrude_length_m": float(path.extrude_length)}
    if waypoints:
        out["positions"] = path.positions.tolist()
        out["extrude"] = path.extrude.tolist()
        out["layer"] = path.layer.tolist()
        out["quaternion"] = np.asarray(path.quaternion).tolist()
    return out
