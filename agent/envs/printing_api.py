"""The ONE place where the client meets the ``printing`` scene's names (case study B, 3D printing).

Every command name, config key and reply field the agent uses is spelled here; the rest of ``agent/`` works with
:class:`PrintStepInfo` (one ``act`` reply) and :class:`PrintResetInfo` (one ``reset`` reply). When the scene
renames a field, change it here. Distances in m, areas in m^2, volumes in m^3, angles in rad, times in s.

The observation travels in one of two forms (see :func:`decode_observation`)::

    {"encoder": str, "shape": [...], "dtype": "float32" | "float16", "values": [float, ...]}
    {"encoder": str, "shape": [...], "dtype": "float16", "base64": str}   # little-endian float16 bytes

Raw SDF grids (64^3 = 262144 values) are sent in the base64 form, never as a JSON float list. Both decode to a
flat float32 array of ``prod(shape)`` values.

Missing fields: every field but the observation of a step reply is optional here and takes the default of
:class:`PrintStepInfo` (``printable`` False, distances and tilt ``inf``: the worst case for the reward); a missing
gain is ``after - before`` when both are present. A step reply without an observation parses with an empty
observation (the reward does not need it); :func:`parse_observation` refuses a reply without one.
"""

from __future__ import annotations

import base64
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

SCENE = "printing"
#: scene class for the in-process backend (the kit's registry entry names the same class)
SCENE_TARGET = "simulation.worker.scenes.printing:PrintingScene"

RESET_COMMAND = "reset"
STEP_COMMAND = "act"
#: the args of the step command: {ACTION_ARG: [7 floats in [-1, 1]]} (6 joints + rotation of the candidate about
#: the TCP z axis)
ACTION_ARG = "action"
ACTION_SIZE = 7
#: the args of the reset command: {SEED_ARG: int}
SEED_ARG = "seed"
#: scene config key that switches per-action screenshots on
SCREENSHOT_CONFIG_KEY = "screenshots"
#: the env's ``observe`` choices: the scene's encoding (its ``encoder``), or it and the objects
#: (:func:`agent.envs.printing.objects_vector`)
OBSERVATIONS = ("encoded", "encoded+objects", "encoded+objects+last")
#: what the action's x, y mean (the env's ``aim``): "field" -- a point of the play field (the scene's action);
#: "block" -- a chosen initial block and an offset from the top of the structure on it (one value more)
AIMS = ("field", "block")

#: PrintStepInfo field -> key in the scene's reply
FIELDS: dict[str, str] = {
    "action": "action",
    "clipped": "clipped",
    "joints": "joints",
    "collision": "collision",
    "collision_hits": "collision_hits",
    "reachable": "reachable",
    "plan": "plan",
    "printable": "printable",
    "printability_ratio": "printability_ratio",
    "printability_reason": "printability_reason",
    "toolpath_failed": "toolpath_failed",
    "toolpath": "toolpath",
    "segment_volume": "segment_volume",
    "segment_size": "segment_size",
    "height_before": "height_before",
    "height_after": "height_after",
    "height_gain": "height_gain",
    "covered_area_before": "covered_area_before",
    "covered_area_after": "covered_area_after",
    "covered_area_gain": "covered_area_gain",
    "displacement_mean": "displacement_mean",
    "displacement_max": "displacement_max",
    "displacement_angle_max": "displacement_angle_max",
    # the FE measures (the scene's fe_analysis; absent without it)
    "fe_max_displacement": "fe_max_displacement",
    "fe_utilisation": "fe_utilisation",
    "tcp_state_distance": "tcp_state_distance",
    "tcp_tilt": "tcp_tilt",
    "tcp_pose": "tcp_pose",
    "segment_count": "segment_count",
    "highest_point": "highest_point",
    # what was built as structures (simulation.sim.components)
    "segments_on_structure": "segments_on_structure",
    "segments_on_table": "segments_on_table",
    "volume_inside": "volume_inside",
    "volume_outside": "volume_outside",
    "tallest_height": "tallest_height",
    "tallest_covered_area": "tallest_covered_area",
    "tallest_segments": "tallest_segments",
    "tallest_on_block": "tallest_on_block",
    "tallest_top": "tallest_top",
    "block_tops": "block_tops",
    "segment_outside_share": "segment_outside_share",
    "observation": "observation",
    "timings": "time_s",
    # reset reply only
    "blocks": "blocks",
}
#: keys inside the reply's ``toolpath`` dict
TOOLPATH_FIELDS: dict[str, str] = {
    "waypoints": "waypoints",
    "length_m": "length_m",
    "layers": "layers",
    "print_time_s": "print_time_s",
}
#: keys inside the reply's ``observation`` dict
OBSERVATION_FIELDS: dict[str, str] = {
    "encoder": "encoder",
    "shape": "shape",
    "dtype": "dtype",
    "values": "values",
    "base64": "base64",
}
OBSERVATION_DTYPES: dict[str, str] = {"float32": "<f4", "float16": "<f2"}

#: the scene's collision classes, in the order it checks them (the first hit is reported)
COLLISION_CLASSES: tuple[str, ...] = ("self", "table", "walls_ceiling", "state")
#: values of the collision class that mean "no collision"
NO_COLLISION: frozenset[Any] = frozenset({None, "none", "", "free"})
#: the scene's printability reasons ("not_evaluated" when the pose collided or was unreachable)
PRINTABILITY_REASONS: tuple[str, ...] = (
    "ok",
    "tilt_exceeded",
    "no_intersection",
    "intersection_too_small",
    "lateral_attachment",
    "blocked",
    "not_evaluated",
)


@dataclass(frozen=True)
class PrintStepInfo:
    """What one print action did, in the agent's words. Distances in m, areas in m^2, angles in rad."""

    #: the action as the scene applied it (7 values, clipped to [-1, 1])
    action: tuple[float, ...] = ()
    clipped: bool = False
    #: the 6 joint angles of the action pose (rad)
    joints: tuple[float, ...] = ()
    #: the first collision class hit, in the scene's check order: "none", "self", "table", "walls_ceiling", "state"
    collision: str | None = None
    collision_hits: tuple[str, ...] = ()
    #: False when P2 found no path from home to the pose (also False when the pose collided)
    reachable: bool = True
    plan: dict[str, Any] = field(default_factory=dict)
    printable: bool = False
    #: 0..1: the normalised inverse intersection volume of a printable candidate, 0 otherwise
    printability_ratio: float = 0.0
    printability_reason: str = "not_evaluated"
    #: the candidate was printable but no tool path could be generated (the paper's ~5 % failures)
    toolpath_failed: bool = False
    toolpath_waypoints: int = 0
    toolpath_length_m: float = 0.0
    toolpath_layers: int = 0
    print_time_s: float = 0.0
    segment_volume: float = 0.0
    #: the share (0..1) of the printed segment's volume outside the play field (0 when nothing was printed)
    segment_outside_share: float = 0.0
    #: (x, y, z) of the candidate segment (m); z is the segment height
    segment_size: tuple[float, ...] = ()
    #: structure height above the table (m)
    height_before: float = 0.0
    height_after: float = 0.0
    height_gain: float = 0.0
    #: the paper's covered floor area: unsupported covered area, the footprint excluded (m^2)
    covered_area_before: float = 0.0
    covered_area_after: float = 0.0
    covered_area_gain: float = 0.0
    #: per-segment displacement from the initial pose after deformation
    displacement_mean: float = 0.0
    displacement_max: float = 0.0
    displacement_angle_max: float = 0.0
    #: the FE analysis of the structure after the last print (m; max von Mises / strength); NaN when the scene
    #: does not run it (its fe_analysis off)
    fe_max_displacement: float = float("nan")
    fe_utilisation: float = float("nan")
    #: TCP to the closest point on the state mesh (m); inf when there is no state mesh
    tcp_state_distance: float = float("inf")
    #: angle between the nozzle (TCP z axis) and the vertical (rad); inf when not reported
    tcp_tilt: float = float("inf")
    #: (x, y, z, qx, qy, qz, qw)
    tcp_pose: tuple[float, ...] = ()
    segment_count: int = 0
    highest_point: tuple[float, ...] = ()
    #: what was built, as structures (the scene's ``simulation.sim.components``): printed segments connected to
    #: an initial block / standing apart on the table; printed volume inside / outside the play field (m^3); the
    #: tallest connected structure inside the field: height (m), covered area (m^2), segments, whether it stands
    #: on a block, its top (x, y, z); per initial block, the top of the structure on it
    segments_on_structure: int = 0
    segments_on_table: int = 0
    volume_inside: float = 0.0
    volume_outside: float = 0.0
    tallest_height: float = 0.0
    tallest_covered_area: float = 0.0
    tallest_segments: int = 0
    tallest_on_block: bool = False
    tallest_top: tuple[float, ...] = ()
    block_tops: tuple[tuple[float, ...], ...] = ()
    #: the flat float32 observation (empty when the reply carried none)
    observation: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.float32))
    observation_encoder: str = ""
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def collided(self) -> bool:
        """A collision of any class, or an unreachable pose: both end the action without a print."""
        return self.collision not in NO_COLLISION or not self.reachable

    @property
    def segment_height(self) -> float:
        """The candidate's full height, ``segment_size[2]`` (m): the most one action can add to the height.
        0 when the size is not reported."""
        return float(self.segment_size[2]) if len(self.segment_size) >= 3 else 0.0

    @property
    def segment_front_face(self) -> float:
        """The candidate's front face, ``segment_size[0] * segment_size[2]`` (x times z, m^2): the most one action
        can add to the covered (unsupported) area, by our reading of the paper. 0 when the size is not reported."""
        if len(self.segment_size) < 3:
            return 0.0
        return float(self.segment_size[0]) * float(self.segment_size[2])

    def as_info(self) -> dict[str, Any]:
        """Flat JSON-able values for the Gymnasium ``info`` dict (no observation, no timings)."""
        return {
            "action": self.action,
            "clipped": self.clipped,
            "joints": self.joints,
            "collision": self.collision,
            "collision_hits": self.collision_hits,
            "collided": self.collided,
            "reachable": self.reachable,
            "printable": self.printable,
            "printability_ratio": self.printability_ratio,
            "printability_reason": self.printability_reason,
            "toolpath_failed": self.toolpath_failed,
            "toolpath_waypoints": self.toolpath_waypoints,
            "toolpath_length_m": self.toolpath_length_m,
            "toolpath_layers": self.toolpath_layers,
            "print_time_s": self.print_time_s,
            "segment_volume": self.segment_volume,
            "segment_outside_share": self.segment_outside_share,
            "segment_size": self.segment_size,
            "height_before": self.height_before,
            "height_after": self.height_after,
            "height_gain": self.height_gain,
            "covered_area_before": self.covered_area_before,
            "covered_area_after": self.covered_area_after,
            "covered_area_gain": self.covered_area_gain,
            "displacement_mean": self.displacement_mean,
            "displacement_max": self.displacement_max,
            "displacement_angle_max": self.displacement_angle_max,
            # None where the FE did not run (NaN here): a NaN in the info compares unequal to itself, which the env
            # checker's determinism check and every replay comparison would take for a difference
            "fe_max_displacement": None if math.isnan(self.fe_max_displacement) else self.fe_max_displacement,
            "fe_utilisation": None if math.isnan(self.fe_utilisation) else self.fe_utilisation,
            "tcp_state_distance": self.tcp_state_distance,
            "tcp_tilt": self.tcp_tilt,
            "tcp_pose": self.tcp_pose,
            "segment_count": self.segment_count,
            "highest_point": self.highest_point,
            **self.build_info(),
        }

    def build_info(self) -> dict[str, Any]:
        """What was built, as structures (the fields after ``highest_point``)."""
        return {
            "segments_on_structure": self.segments_on_structure,
            "segments_on_table": self.segments_on_table,
            "volume_inside": self.volume_inside,
            "volume_outside": self.volume_outside,
            "tallest_height": self.tallest_height,
            "tallest_covered_area": self.tallest_covered_area,
            "tallest_segments": self.tallest_segments,
            "tallest_on_block": self.tallest_on_block,
            "tallest_top": self.tallest_top,
            "block_tops": self.block_tops,
        }


@dataclass(frozen=True)
class PrintResetInfo:
    """The state after a reset: the observation and the structure's measures."""

    observation: np.ndarray
    observation_encoder: str = ""
    height: float = 0.0
    covered_area: float = 0.0
    segment_count: int = 0
    highest_point: tuple[float, ...] = ()
    #: the initial blocks as the scene describes them (passed through unchanged)
    blocks: tuple[Any, ...] = ()
    #: the tallest connected structure at the start (an initial block's height, or 0) and its top (x, y, z)
    tallest_height: float = 0.0
    tallest_top: tuple[float, ...] = ()
    #: per initial block, its top (x, y, z)
    block_tops: tuple[tuple[float, ...], ...] = ()


# ---------------------------------------------------------------------------------------------- parsing helpers
def _float(value: Any, default: float) -> float:
    """``default`` for a missing (None) value; NaN and inf pass through (the reward treats them)."""
    return default if value is None else float(value)


def _int(value: Any) -> int:
    """0 for a missing or non-finite value."""
    if value is None:
        return 0
    f = float(value)
    return int(f) if math.isfinite(f) else 0


def _floats(value: Any) -> tuple[float, ...]:
    return () if value is None else tuple(float(x) for x in value)


def _pose(value: Any) -> tuple[float, ...]:
    """A pose as ``(x, y, z, qx, qy, qz, qw)``: from ``{"position", "quaternion"}`` or a flat sequence."""
    if not value:
        return ()
    if isinstance(value, Mapping):
        return tuple(float(x) for x in (*value["position"], *value["quaternion"]))
    return tuple(float(x) for x in value)


def _gain(content: Mapping[str, Any], gain: str, before: str, after: str) -> float:
    """The reply's gain; ``after - before`` when it is missing and both are present; else 0."""
    f = FIELDS
    value = content.get(f[gain])
    if value is not None:
        return float(value)
    b, a = content.get(f[before]), content.get(f[after])
    return float(a) - float(b) if a is not None and b is not None else 0.0


def decode_observation(obs: Mapping[str, Any]) -> np.ndarray:
    """An observation dict (``values`` or ``base64`` form, see the module doc) -> flat float32 array.

    Raises ValueError for an unknown dtype, a dict with neither or both of ``values``/``base64``, or a count of
    values that does not match ``shape``.
    """
    o = OBSERVATION_FIELDS
    dtype = str(obs.get(o["dtype"], "float32"))
    if dtype not in OBSERVATION_DTYPES:
        raise ValueError(f"expected observation dtype in {sorted(OBSERVATION_DTYPES)}, got {dtype!r}")
    has_values, has_b64 = obs.get(o["values"]) is not None, obs.get(o["base64"]) is not None
    if has_values == has_b64:
        raise ValueError(f"expected exactly one of {o['values']!r} or {o['base64']!r} in the observation")
    if has_b64:
        raw = base64.b64decode(obs[o["base64"]], validate=True)
        arr = np.frombuffer(raw, dtype=np.dtype(OBSERVATION_DTYPES[dtype])).astype(np.float32)
    else:
        arr = np.asarray(obs[o["values"]], dtype=np.float64).astype(np.float32).reshape(-1)
    shape = obs.get(o["shape"])
    if shape is not None:
        n = math.prod(int(s) for s in shape)
        if arr.size != n:
            raise ValueError(f"expected {n} observation values for shape {list(shape)}, got {arr.size}")
    return arr.reshape(-1)


def encode_observation(values: np.ndarray, encoder: str = "", *, as_base64: bool = True) -> dict[str, Any]:
    """The inverse of :func:`decode_observation` (for tests and fakes): float16 base64, or a float32 value list."""
    arr = np.asarray(values)
    o = OBSERVATION_FIELDS
    out: dict[str, Any] = {o["encoder"]: encoder, o["shape"]: list(arr.shape)}
    if as_base64:
        out[o["dtype"]] = "float16"
        out[o["base64"]] = base64.b64encode(arr.astype("<f2").tobytes()).decode("ascii")
    else:
        out[o["dtype"]] = "float32"
        out[o["values"]] = arr.astype(np.float32).reshape(-1).tolist()
    return out


def parse_observation(content: Mapping[str, Any]) -> np.ndarray:
    """The flat float32 observation of a reset or step reply. Raises KeyError when the reply has none."""
    obs = content.get(FIELDS["observation"])
    if obs is None:
        raise KeyError(f"expected {FIELDS['observation']!r} in the scene reply, got keys {sorted(content)}")
    return decode_observation(obs)


def _encoder(content: Mapping[str, Any]) -> str:
    obs = content.get(FIELDS["observation"])
    return str(obs.get(OBSERVATION_FIELDS["encoder"], "")) if isinstance(obs, Mapping) else ""


def parse_step(content: Mapping[str, Any]) -> PrintStepInfo:
    """A scene ``act`` reply -> :class:`PrintStepInfo` (missing fields take the dataclass defaults)."""
    f = FIELDS
    t = TOOLPATH_FIELDS
    collision = content.get(f["collision"])
    toolpath: Mapping[str, Any] = content.get(f["toolpath"]) or {}
    hits: Sequence[Any] = content.get(f["collision_hits"]) or ()
    obs = (
        parse_observation(content)
        if content.get(f["observation"]) is not None
        else np.zeros(0, dtype=np.float32)
    )
    return PrintStepInfo(
        action=_floats(content.get(f["action"])),
        clipped=bool(content.get(f["clipped"], False)),
        joints=_floats(content.get(f["joints"])),
        collision=None if collision is None else str(collision),
        collision_hits=tuple(str(h) for h in hits),
        reachable=bool(content.get(f["reachable"], True)),
        plan=dict(content.get(f["plan"]) or {}),
        printable=bool(content.get(f["printable"], False)),
        printability_ratio=_float(content.get(f["printability_ratio"]), 0.0),
        printability_reason=str(content.get(f["printability_reason"]) or "not_evaluated"),
        toolpath_failed=bool(content.get(f["toolpath_failed"], False)),
        toolpath_waypoints=_int(toolpath.get(t["waypoints"])),
        toolpath_length_m=_float(toolpath.get(t["length_m"]), 0.0),
        toolpath_layers=_int(toolpath.get(t["layers"])),
        print_time_s=_float(toolpath.get(t["print_time_s"]), 0.0),
        segment_volume=_float(content.get(f["segment_volume"]), 0.0),
        segment_size=_floats(content.get(f["segment_size"])),
        height_before=_float(content.get(f["height_before"]), 0.0),
        height_after=_float(content.get(f["height_after"]), 0.0),
        height_gain=_gain(content, "height_gain", "height_before", "height_after"),
        covered_area_before=_float(content.get(f["covered_area_before"]), 0.0),
        covered_area_after=_float(content.get(f["covered_area_after"]), 0.0),
        covered_area_gain=_gain(content, "covered_area_gain", "covered_area_before", "covered_area_after"),
        displacement_mean=_float(content.get(f["displacement_mean"]), 0.0),
        displacement_max=_float(content.get(f["displacement_max"]), 0.0),
        displacement_angle_max=_float(content.get(f["displacement_angle_max"]), 0.0),
        fe_max_displacement=_float(content.get(f["fe_max_displacement"]), float("nan")),
        fe_utilisation=_float(content.get(f["fe_utilisation"]), float("nan")),
        tcp_state_distance=_float(content.get(f["tcp_state_distance"]), float("inf")),
        tcp_tilt=_float(content.get(f["tcp_tilt"]), float("inf")),
        tcp_pose=_pose(content.get(f["tcp_pose"])),
        segment_count=_int(content.get(f["segment_count"])),
        highest_point=_floats(content.get(f["highest_point"])),
        segments_on_structure=_int(content.get(f["segments_on_structure"])),
        segments_on_table=_int(content.get(f["segments_on_table"])),
        volume_inside=_float(content.get(f["volume_inside"]), 0.0),
        volume_outside=_float(content.get(f["volume_outside"]), 0.0),
        tallest_height=_float(content.get(f["tallest_height"]), 0.0),
        tallest_covered_area=_float(content.get(f["tallest_covered_area"]), 0.0),
        tallest_segments=_int(content.get(f["tallest_segments"])),
        tallest_on_block=bool(content.get(f["tallest_on_block"], False)),
        tallest_top=_floats(content.get(f["tallest_top"])),
        block_tops=tuple(_floats(t) for t in content.get(f["block_tops"]) or ()),
        segment_outside_share=_float(content.get(f["segment_outside_share"]), 0.0),
        observation=obs,
        observation_encoder=_encoder(content),
        timings={str(k): float(v) for k, v in (content.get(f["timings"]) or {}).items()},
    )


def parse_reset(content: Mapping[str, Any]) -> PrintResetInfo:
    """A scene ``reset`` reply -> :class:`PrintResetInfo` (the observation is required)."""
    f = FIELDS
    return PrintResetInfo(
        observation=parse_observation(content),
        observation_encoder=_encoder(content),
        height=_float(content.get(f["height_after"]), 0.0),
        covered_area=_float(content.get(f["covered_area_after"]), 0.0),
        segment_count=_int(content.get(f["segment_count"])),
        highest_point=_floats(content.get(f["highest_point"])),
        blocks=tuple(content.get(f["blocks"]) or ()),
        tallest_height=_float(content.get(f["tallest_height"]), 0.0),
        tallest_top=_floats(content.get(f["tallest_top"])),
        block_tops=tuple(_floats(t) for t in content.get(f["block_tops"]) or ()),
    )
