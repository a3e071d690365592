"""The spec of ``printing`` (case study B): its config, the args of its commands and their docs.

Light on purpose (pydantic only): the instance manager loads it to validate a call's args without importing
pybullet or the geometry stack; :mod:`simulation.worker.scenes.printing` hosts the scene.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

from simulation.worker.scenes.spec import (
    FILE_REF_PATTERN,
    CommandSpec,
    FileFolders,
    NoArgs,
    SceneConfig,
    SceneSpec,
    named_file,
)

Finite = Annotated[float, Field(allow_inf_nan=False)]
Length = Annotated[float, Field(gt=0.01, le=0.5)]
Angle = Annotated[float, Field(ge=0.0, le=180.0)]
GridSize = Annotated[int, Field(ge=8, le=128)]
BlockCount = Annotated[int, Field(ge=0, le=12)]

#: the centre of the joint action, chosen by measurement (bench/printing_action_share.py, bench/RESULTS.md): the nozzle
#: straight down 0.25 m over the play field's centre (x -0.75, y 0), the IK branch with the largest printable share
#: of uniform random actions (0.9 % with permission to seed, 0.1 % without; the case A home pose and UR's zero pose:
#: 0 and 0.07 %)
CENTRE_POSE = (-0.2204, -1.0889, 1.2600, 1.3997, 1.5708, -1.7912)
#: where the project's trained CAE weights ship (``simulation.state.encoders.SHIPPED_WEIGHTS_DIR`` is the same folder)
SHIPPED_WEIGHTS_DIR = Path(__file__).resolve().parents[2] / "state" / "weights"
ENCODERS = ("cp1", "cp4", "cp12", "cp4t", "raw", "cae144", "cae256", "heights16", "none")


class PrintingConfig(SceneConfig):
    # -- the action
    action_mode: Literal["joints", "pose"] = Field(
        default="joints",
        description="joints: the paper's action, 6 joint offsets from centre_pose (axes 1-3 +-joint_span[0..2], "
                    "4-6 +-joint_span[3..5]) and the candidate's rotation; pose: TCP position over the play volume, "
                    "a nozzle tilt bounded by max_tilt_deg, the TCP's yaw and the candidate's rotation, solved by "
                    "closed-form IK (see bench/printing_action_share.py for the printable share of each)")
    centre_pose: tuple[Finite, Finite, Finite, Finite, Finite, Finite] = Field(
        default=CENTRE_POSE, description="joints (rad) at action 0 in the joints mode; the IK reference in pose mode")
    joint_span_deg: tuple[Angle, Angle, Angle, Angle, Angle, Angle] = Field(
        default=(45.0, 45.0, 45.0, 90.0, 90.0, 90.0), description="per axis, degrees per unit of action (the paper)")
    rotation_span_deg: Angle = Field(default=90.0, description="candidate rotation about TCP z per unit of action "
                                                               "(a cuboid repeats every 180 deg)")
    max_tilt_deg: float = Field(default=45.0, ge=0.0, le=90.0, description="pose mode: largest nozzle tilt")
    yaw_span_deg: Angle = Field(default=90.0, description="pose mode: TCP yaw about the vertical per unit of action")
    pose_z_range: tuple[Finite, Finite] = Field(default=(0.0, 0.4), description="pose mode: TCP height range, m "
                                                                               "above the table")
    pose_height: Literal["table", "structure"] = Field(
        default="table",
        description="pose mode, what the action's height value means: table -- the TCP's height over "
                    "pose_z_range; structure -- how deep the candidate sinks below where it first touches what "
                    "lies under it (the structure, else the table) when lowered vertically, over pose_embed_range")
    pose_embed_range: tuple[Finite, Finite] = Field(
        default=(0.0, 0.03), description="pose_height=structure: the candidate's depth into what lies under it, "
                                           "m (negative: a gap above it)")
    # -- the cell, the play field and volume
    field_center: tuple[Finite, Finite] = Field(default=(-0.75, 0.0), description="play field centre (x, y), m")
    field_size: tuple[Length, Length] = Field(default=(0.5, 0.5), description="play field extent (x, y), m")
    volume_height: Length = Field(default=0.5, description="play volume height above the table (the SDF's box)")
    sdf_shape: tuple[GridSize, GridSize, GridSize] = Field(default=(64, 64, 64), description="SDF grid points per axis")
    # -- the episode's start
    initial_blocks: tuple[BlockCount, BlockCount] = Field(default=(1, 3),
                                                          description="min, max count of initial blocks")
    block_size: tuple[Length, Length, Length] = Field(default=(0.09, 0.09, 0.09), description="x, y, z, m")
    block_region: tuple[Length, Length] = Field(default=(0.4, 0.4), description="where initial blocks stand "
                                                                                "(x, y extent around the centre)")
    block_positions: list[tuple[Finite, Finite, Finite]] | None = Field(
        default=None, max_length=12,
        description="the initial blocks placed, not drawn: x, y (m, world) and yaw (deg) of each, every block "
                    "inside the play field and none overlapping another (their circumscribed circles apart); "
                    "initial_blocks is then ignored. For sweeps that move one block over the field "
                    "(bench/sense_baselines.py)")
    seed_on_table: bool = Field(default=True, description="the paper's permission to seed: the table counts as "
                                                          "support, so a segment may start a new structure on it")
    # -- printing
    segment_size: tuple[Length, Length, Length] = Field(default=(0.09, 0.09, 0.09), description="candidate x, y, z")
    max_segments: int = Field(default=64, ge=1, le=500, description="printed segments before a reset is needed")
    # -- deformation
    material: Literal["rigid", "ninjaflex"] = Field(default="ninjaflex", description="material preset: of the "
                                                    "shape-matching deformation and, with fe_analysis, of the FE")
    fe_analysis: bool = Field(default=False, description="after each print, a linear-elastic FE analysis of the "
                              "structure under its weight (geometry_service.lib.fe, the material's constants): "
                              "fe_max_displacement, fe_utilisation, ... beside the PBD measures (~45 ms per print)")
    fe_spacing: float | None = Field(default=None, ge=0.02, le=0.1, description="the FE's voxel edge, m (None: "
                                     "geometry_service.lib.tolerances.FE_SPACING, 0.045)")
    stiffness: float | None = Field(default=None, gt=0.0, le=1.0, description="override of the preset's "
                                                                              "shape-matching stiffness")
    damping: float | None = Field(default=None, ge=0.0, lt=1.0, description="override of the preset's damping")
    deformation_iterations: int = Field(default=50, ge=1, le=2000, description="damped iterations per attach")
    particle_spacing: float = Field(default=0.02, gt=0.004, le=0.1, description="particle grid of a segment, m")
    link_distance: float = Field(default=0.03, gt=0.0, le=0.2, description="particles this close link clusters "
                                 "(above particle_spacing, so that a segment links to what it stands on)")
    # -- observation
    encoder: Literal["cp1", "cp4", "cp12", "cp4t", "raw", "cae144", "cae256", "heights16", "none"] = Field(
        default="cp4", description="what the reply's observation holds: a CP decomposition of the SDF (cp*; cp4t: "
                                   "of the SDF truncated at 3 voxels, whose far field the scene does not compute), the "
                                   "SDF itself (raw, float16 base64), the paper's CAE (cae*, needs trained weights), "
                                   "the structure's height field over a 16 x 16 grid (heights16, not the paper's) "
                                   "or nothing")
    encoder_weights: str | None = Field(
        default=None, pattern=FILE_REF_PATTERN,
        description="a cae encoder's weights by name (cae144 or cae144.pt): a .pt file of the shipped weights "
                    "(simulation/state/weights) or of the manager's weights folder (DEEPBUILDER_MANAGER_WEIGHTS_DIR); "
                    "an absolute path on the server only with the admin token. None: the shipped weights of the "
                    "encoder")
    # -- planning (as case A)
    planner: Literal["BiTRRT", "RRTConnect"] = Field(default="BiTRRT", description="P2 planner (the paper: BiTRRT)")
    plan_max_iterations: int = Field(default=1000, ge=1, le=1_000_000, description="planner iterations per action")
    plan_timeout_s: float = Field(default=3.0, gt=0.0, le=60.0, description="wall-clock guard per plan")
    plan_resolution: float = Field(default=0.003, gt=0.0, le=0.1, description="motion-check step, fraction of extent")
    plan_range: float = Field(default=0.5, ge=0.0, le=10.0, description="longest tree extension, rad (0: OMPL's)")
    plan_connection_range: float = Field(default=3.0, ge=0.0, le=100.0, description="BiTRRT: trees closer than "
                                                                                    "this (rad) try to join")
    plan_direct_first: bool = Field(default=True, description="accept a collision-free straight joint segment")
    tool_clearance: bool = Field(default=True, description="sweep the print tool (nozzle and head) along the tool "
                                 "path against the state and the table: a path it cannot follow prints nothing "
                                 "(toolpath_failed); false: the paper's printability measure alone")
    # -- pictures
    screenshots: bool = Field(default=False, description="save a PNG after every act in the session directory")
    screenshot_colour_by: Literal["none", "displacement", "von_mises"] = Field(
        default="none", description="those PNGs (and the eval renders) with the segments coloured by the FE analysis "
                                    "(as the screenshot command's colour_by)")
    screenshot_size: tuple[Annotated[int, Field(ge=16, le=1280)], Annotated[int, Field(ge=16, le=960)]] = Field(
        default=(256, 256), description="width, height")

    @model_validator(mode="after")
    def _ranges(self) -> PrintingConfig:
        lo, hi = self.initial_blocks
        if not 0 <= lo <= hi <= 12:
            raise ValueError(f"expected 0 <= initial_blocks min <= max <= 12, got {list(self.initial_blocks)}")
        if not self.seed_on_table and lo == 0:
            raise ValueError("expected at least one initial block without seed_on_table (nothing could ever "
                             f"print), got initial_blocks {list(self.initial_blocks)}")
        if self.pose_z_range[0] >= self.pose_z_range[1]:
            raise ValueError(f"expected pose_z_range min < max, got {list(self.pose_z_range)}")
        e0, e1 = self.pose_embed_range
        if not -0.1 <= e0 < e1 <= 0.1:
            raise ValueError(f"expected -0.1 <= pose_embed_range min < max <= 0.1 (m), got {[e0, e1]}")
        if self.pose_height == "structure" and self.action_mode != "pose":
            raise ValueError("expected action_mode pose with pose_height structure (it reads the pose action's "
                             f"height value), got action_mode {self.action_mode}")
        if min(self.sdf_shape) < 8 or max(self.sdf_shape) > 128:
            raise ValueError(f"expected sdf_shape sizes within 8..128, got {list(self.sdf_shape)}")
        if self.block_positions is not None:
            self._check_positions(self.block_positions)
        if any(b > f for b, f in zip(self.block_region, self.field_size, strict=True)):
            raise ValueError(f"expected block_region within field_size {list(self.field_size)}, "
                             f"got {list(self.block_region)}")
        return self

    def _check_positions(self, positions: list[tuple[float, float, float]]) -> None:
        if not self.seed_on_table and not positions:
            raise ValueError("expected at least one block in block_positions without seed_on_table, got none")
        half = (self.block_size[0] ** 2 + self.block_size[1] ** 2) ** 0.5 / 2
        (fx, fy), (sx, sy) = self.field_center, self.field_size
        for k, (x, y, _) in enumerate(positions):
            if abs(x - fx) > sx / 2 - half or abs(y - fy) > sy / 2 - half:
                raise ValueError(f"expected block_positions[{k}] within the play field (x {fx - sx / 2 + half:.3f}.."
                                 f"{fx + sx / 2 - half:.3f}, y {fy - sy / 2 + half:.3f}..{fy + sy / 2 - half:.3f} "
                                 f"m for a block's circumscribed circle), got x {x}, y {y}")
            for j in range(k):
                ox, oy, _ = positions[j]
                if ((x - ox) ** 2 + (y - oy) ** 2) ** 0.5 < 2 * half:
                    raise ValueError(f"expected block_positions {j} and {k} at least {2 * half:.3f} m apart (their "
                                     f"circumscribed circles), got {((x - ox) ** 2 + (y - oy) ** 2) ** 0.5:.3f} m")

    def resolve_files(self, folders: FileFolders, *, trusted: bool) -> Self:
        if self.encoder_weights is None:
            return self
        path = named_file(self.encoder_weights, "encoder_weights",
                          [("the shipped weights", SHIPPED_WEIGHTS_DIR),
                           ("the weights folder (DEEPBUILDER_MANAGER_WEIGHTS_DIR)", folders.weights)],
                          suffix=".pt", trusted=trusted)
        return self.model_copy(update={"encoder_weights": str(path)})


class ResetArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seed: int | None = Field(default=None, ge=0, le=2**32 - 1, description="seeds the initial blocks and the "
                                                                            "planner; same seed, same episode")


class ActArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    action: list[Finite] = Field(min_length=7, max_length=7, description="7 values in [-1, 1]")
    waypoints: bool = Field(default=False, description="include the tool path's way points in the reply")


class PoseArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    action: list[Finite] = Field(min_length=7, max_length=7, description="7 values in [-1, 1]")


class ToolpathArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    index: int = Field(default=-1, ge=-500, le=499, description="which printed segment (-1: the last)")


class ExportArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    format: Literal["glb", "3dm", "stl", "obj", "ply"] = "glb"
    toolpaths: bool = Field(default=True, description="include every printed segment's tool path")
    colour_by: Literal["none", "displacement", "von_mises"] = Field(
        default="none", description="glb / 3dm: colour the structure's vertices by the FE analysis under its weight "
                                    "(displacement in m, von Mises stress in Pa), with a colour bar")


class RestoreArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    snapshot: int = Field(ge=0, le=2**31 - 1, description="the id a snapshot answered")
    drop: bool = Field(default=False, description="forget the snapshot after restoring it")


class ScreenshotArgs(BaseModel):
    model_config = ConfigDict(extra="forbid")
    width: int = Field(default=256, ge=16, le=1280)
    height: int = Field(default=256, ge=16, le=960)
    arm: Literal["home", "last"] = Field(default="home", description="the arm at home (the structure in full view) "
                                                                     "or at the last action's pose")
    colour_by: Literal["none", "displacement", "von_mises"] = Field(
        default="none", description="colour each printed segment by the FE analysis under its weight (its largest "
                                    "displacement, m, or von Mises stress, Pa), with a colour bar")


SPEC = SceneSpec(
    name="printing",
    description="Case study B: a UR10 with a print head prints 9 cm segments onto a structure; one act = P1, P2, "
                "printability, tool path, union, deformation, measures, SDF and its encoding.",
    config=PrintingConfig,
    commands={
        "reset": CommandSpec(ResetArgs, "Seeded initial blocks on the play field, robot home; the observation."),
        "act": CommandSpec(ActArgs, "One action: P1 pose check (self / table / walls_ceiling / state), P2 path from "
                                    "home, printability, tool path, union, deformation, measures, observation (see "
                                    "simulation.worker.scenes.printing)."),
        "collision_check": CommandSpec(PoseArgs, "P1 only: the collision class of an action pose (nothing prints)."),
        "plan": CommandSpec(PoseArgs, "P2 only: a path from home to an action pose (nothing prints)."),
        "state": CommandSpec(NoArgs, "Measures of the structure, its blocks and segments with their displacements."),
        "state_mesh": CommandSpec(NoArgs, "The state mesh: vertices (n, 3) and faces (m, 3) as lists."),
        "toolpath": CommandSpec(ToolpathArgs, "A printed segment's tool path with its way points."),
        "sdf": CommandSpec(NoArgs, "The SDF of the state over the play volume, float16 base64 (never a float list)."),
        "export": CommandSpec(ExportArgs, "Write the state mesh (and tool paths) as GLB / .3dm / STL / OBJ / PLY into "
                                          "the session directory."),
        "snapshot": CommandSpec(NoArgs, "Keep the scene's state (the structure with its deformation and contacts, "
                                        "the measures, the observation, the arm, the action count) in the worker; "
                                        "its id. The oldest of more than 256 is forgotten."),
        "restore": CommandSpec(RestoreArgs, "Return to a snapshot: the next acts answer bit for bit as they did "
                                            "after it; the measures and observation of the state restored."),
        "screenshot": CommandSpec(ScreenshotArgs, "Render the cell and the structure (TinyRenderer) into a PNG in "
                                                  "the session directory."),
    },
    scene="simulation.worker.scenes.printing:PrintingScene",
)
