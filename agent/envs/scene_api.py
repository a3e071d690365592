"""The ONE place where the client meets the ``block_stacking`` scene's names.

Every command name, config key and reply field the agent uses is spelled here; the rest of
``agent/`` works with :class:`StepInfo`. When the scene renames a field, change it here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

SCENE = "block_stacking"
#: scene class for the in-process backend (the kit's registry entry names the same class)
SCENE_TARGET = "simulation.worker.scenes.block_stacking:BlockStackingScene"

RESET_COMMAND = "reset"
STEP_COMMAND = "act"
#: the args of the step command: {ACTION_ARG: [6 floats in [-1, 1]]}
ACTION_ARG = "action"
#: the args of the reset command: {SEED_ARG: int}
SEED_ARG = "seed"
#: scene config key that switches per-action screenshots on
SCREENSHOT_CONFIG_KEY = "screenshots"

#: StepInfo field -> key in the scene's reply
FIELDS: dict[str, str] = {
    "height_field": "height_field",
    "tower_height_before": "tower_height_before",
    "tower_height": "tower_height_after",
    "stack_blocks_before": "stack_blocks_before",
    "stack_blocks": "stack_blocks_after",
    "height_grew": "height_grew",
    "tower_tip": "tower_tip",
    "tcp_pose": "tcp_pose",
    "tcp_tip_distance": "tcp_tip_distance",
    "tcp_block_distance": "tcp_block_distance",
    "tcp_block_angle": "tcp_block_angle",
    "stuck": "stuck",
    "collapsed": "collapsed",
    "grew": "grew",
    "block_count": "block_count",
    "collision": "collision",
    "reachable": "reachable",
    "clipped": "clipped",
    "timings": "time_s",
}
#: values of the collision class that mean "no collision"
NO_COLLISION: frozenset[Any] = frozenset({None, "none", "", "free"})
#: the scene's height field unit is metres; heights are divided by this to normalise the observation
HEIGHT_SCALE_M = 1.6
GRID = (12, 12)
#: the scene's default play field (its config keys ``field_center`` and ``field_size``, m): the tip observation is
#: normalised over it the way the pose action spans it, so that the action pointing at the tip equals the tip's values
FIELD_CENTER_M = (-0.70, 0.0)
FIELD_SIZE_M = (0.96, 0.96)
FIELD_CENTER_KEY, FIELD_SIZE_KEY = "field_center", "field_size"
#: the env's ``observe`` choices: the paper's height field, or it and the tallest stack's top
OBSERVATIONS = ("heights", "heights+tip")
#: a block is 12 x 12 x 8 cm
BLOCK_HEIGHT_M = 0.08


def tower_blocks(height_m: float) -> int:
    """A tower height in 8 cm layers (1 cm tolerance; one block on its side, 12 cm, is 1). This is the height
    measure; the default measure of a tower is the scene's stack count (``StepInfo.stack_blocks``)."""
    return int((height_m + 0.01) // BLOCK_HEIGHT_M)


@dataclass(frozen=True)
class StepInfo:
    """What one action did, in the agent's words. Distances in m, angles in rad."""

    height_field: np.ndarray  # (12, 12) float, metres above the table
    #: top of the highest block of a stack on the play field (m above the table)
    tower_height: float
    tower_height_before: float = 0.0
    #: blocks in the tallest connected stack on the play field (the default tower measure)
    stack_blocks: int = 0
    stack_blocks_before: int = 0
    collision: str | None = None
    #: False when P2 found no path to a collision-free pose: the paper discards the action with a penalty
    reachable: bool = True
    tcp_tip_distance: float = float("inf")
    tcp_block_distance: float = float("inf")
    tcp_block_angle: float = float("inf")
    stuck: bool = False
    collapsed: bool = False
    #: the tallest stack gained a block (the new block is in a stack on the field)
    grew: bool = False
    #: the tower height rose by more than 1 cm with the new block in a stack on the field
    height_grew: bool = False
    block_count: int = 0
    clipped: bool = False
    tower_tip: tuple[float, ...] = ()
    tcp_pose: tuple[float, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def collided(self) -> bool:
        """A collision of any class, or an unreachable pose: both end the action with the collision penalty."""
        return self.collision not in NO_COLLISION or not self.reachable

    def as_info(self) -> dict[str, Any]:
        """Flat JSON-able values for the Gymnasium ``info`` dict (no height field: that is the observation)."""
        return {
            "tower_height": self.tower_height,
            "tower_height_before": self.tower_height_before,
            "stack_blocks": self.stack_blocks,
            "stack_blocks_before": self.stack_blocks_before,
            "collision": self.collision,
            "collided": self.collided,
            "reachable": self.reachable,
            "tcp_tip_distance": self.tcp_tip_distance,
            "tcp_block_distance": self.tcp_block_distance,
            "tcp_block_angle": self.tcp_block_angle,
            "stuck": self.stuck,
            "collapsed": self.collapsed,
            "grew": self.grew,
            "height_grew": self.height_grew,
            "block_count": self.block_count,
            "clipped": self.clipped,
            "tower_tip": self.tower_tip,
            "tcp_pose": self.tcp_pose,
            "timings": self.timings,
        }


def _float(value: Any, default: float) -> float:
    return default if value is None else float(value)


def height_field_of(content: Mapping[str, Any]) -> np.ndarray:
    """The (12, 12) height field of a reset or step reply."""
    hf = np.asarray(content[FIELDS["height_field"]], dtype=np.float64).reshape(GRID)
    return hf


def tip_of(content: Mapping[str, Any]) -> tuple[tuple[float, ...], int]:
    """The tallest stack's top ``(x, y, z)`` (m; empty when the reply has none) and its blocks, of a reset or step
    reply."""
    tip = content.get(FIELDS["tower_tip"])
    return (() if tip is None else tuple(float(x) for x in tip)), int(content.get(FIELDS["stack_blocks"]) or 0)


def _pose(value: Any) -> tuple[float, ...]:
    """A pose as ``(x, y, z, qx, qy, qz, qw)``: from ``{"position", "quaternion"}`` or a flat sequence."""
    if not value:
        return ()
    if isinstance(value, Mapping):
        return tuple(float(x) for x in (*value["position"], *value["quaternion"]))
    return tuple(float(x) for x in value)


def parse_step(content: Mapping[str, Any]) -> StepInfo:
    """A scene step reply -> :class:`StepInfo`."""
    f = FIELDS
    collision = content.get(f["collision"])
    tip = content.get(f["tower_tip"])
    tip = () if tip is None else tip
    return StepInfo(
        height_field=height_field_of(content),
        tower_height=_float(content.get(f["tower_height"]), 0.0),
        tower_height_before=_float(content.get(f["tower_height_before"]), 0.0),
        stack_blocks=int(content.get(f["stack_blocks"]) or 0),
        stack_blocks_before=int(content.get(f["stack_blocks_before"]) or 0),
        collision=None if collision is None else str(collision),
        reachable=bool(content.get(f["reachable"], True)),
        tcp_tip_distance=_float(content.get(f["tcp_tip_distance"]), float("inf")),
        tcp_block_distance=_float(content.get(f["tcp_block_distance"]), float("inf")),
        tcp_block_angle=_float(content.get(f["tcp_block_angle"]), float("inf")),
        stuck=bool(content.get(f["stuck"], False)),
        collapsed=bool(content.get(f["collapsed"], False)),
        grew=bool(content.get(f["grew"], False)),
        height_grew=bool(content.get(f["height_grew"], False)),
        block_count=int(content.get(f["block_count"]) or 0),
        clipped=bool(content.get(f["clipped"], False)),
        tower_tip=tuple(float(x) for x in tip),
        tcp_pose=_pose(content.get(f["tcp_pose"])),
        timings={str(k): float(v) for k, v in (content.get(f["timings"]) or {}).items()},
    )
