"""What a designer can ask for: a brief, as JSON validated by pydantic (issue 35).

A brief names a **family** (``kind``) and its parameters; placements may be ranges (``[lo, hi]``) that
:meth:`Brief.draw` samples per episode, so that one brief is a distribution of concrete goals (:class:`Goal`).
Lengths in m in the world frame of the printing cell (the play field is ``field_center`` +- ``field_size / 2``,
z = 0 the table top). Families:

* ``column``: the structure over a point reaches a height (``at``: a point, ranges, or ``"block"`` -- on an initial
  block, chosen by the episode's seed);
* ``canopy``: material over a rectangle of the table at a height (``open_below``: the lowest material there at
  least this high, so a canopy and not a solid block, when > 0);
* ``bridge``: the two initial blocks (the scene's ``initial_blocks`` fixed to two) connected by printed material;
* ``shape``: a target shape from :data:`SHAPES` (or boxes given in the brief, or a closed mesh file: ``"mesh":
  "arch.stl"`` with ``units`` and ``origin``, see :mod:`agent.briefs.target_mesh`) placed at a drawn x, y and yaw,
  built when the built volume matches it within an intersection-over-union.

Every brief may ask the structural check (``structural``: it holds under its own weight by the FE analysis of
``geometry_service.lib.fe``, read from the scene where it reports it; see :mod:`agent.briefs.checks`).
``split`` is ``train`` or ``held_out``: held-out briefs hold placements and shapes never trained on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, TypeAdapter, ValidationInfo, model_validator

from agent.briefs.target_mesh import Origin, TargetMesh, Units, load_target
from simulation.worker.scenes.printing_spec import PrintingConfig

Finite = Annotated[float, Field(allow_inf_nan=False)]
#: a value or a range [lo, hi] drawn uniformly per episode
Range = Finite | tuple[Finite, Finite]
Height = Annotated[float, Field(gt=0.0, le=0.5, allow_inf_nan=False)]
#: a canopy's side (m), or a range of them drawn per episode
Side = Annotated[float, Field(gt=0.0, le=0.5, allow_inf_nan=False)]

#: the target shapes' library: boxes (centre x, y, z and size x, y, z in m, in the shape's frame: x, y centred on
#: the placement, z from the table up) -- 9 cm cubes, the segment's size, as the bricks
_C = 0.09
SHAPES: dict[str, tuple[tuple[float, float, float, float, float, float], ...]] = {
    # a wall three segments long, one high
    "wall": ((-_C, 0.0, _C / 2, _C, _C, _C), (0.0, 0.0, _C / 2, _C, _C, _C), (_C, 0.0, _C / 2, _C, _C, _C)),
    # a stair of three steps: 1, 2 and 3 segments high
    "stair": ((-_C, 0.0, _C / 2, _C, _C, _C), (0.0, 0.0, _C, _C, _C, 2 * _C), (_C, 0.0, 1.5 * _C, _C, _C, 3 * _C)),
    # an arch: two piers two segments high, a lintel over the gap of one segment
    "arch": ((-_C, 0.0, _C, _C, _C, 2 * _C), (_C, 0.0, _C, _C, _C, 2 * _C), (0.0, 0.0, 2.5 * _C, 3 * _C, _C, _C)),
    # an overhang: a pier two high and a cantilever of one segment at its top
    "overhang": ((0.0, 0.0, _C, _C, _C, 2 * _C), (_C, 0.0, 1.5 * _C, _C, _C, _C)),
}
Kind = Literal["column", "canopy", "bridge", "shape"]
#: the play field and volume a mesh must fit: the printing scene's defaults (a brief's ``scene`` may set others)
_FIELD_SIZE: tuple[float, float] = PrintingConfig.model_fields["field_size"].default
_VOLUME_HEIGHT: float = PrintingConfig.model_fields["volume_height"].default


class _Base(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=80, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    split: Literal["train", "held_out"] = "train"
    #: scene config keys this brief needs (e.g. the bridge's two blocks); merged over the env's
    scene: dict[str, Any] = Field(default_factory=dict)
    #: actions a play may take for this brief (the env's max_actions)
    max_actions: int = Field(default=12, ge=1, le=64)
    #: ask the FE check too (holds under its own weight): see agent.briefs.checks.structural_holds
    structural: bool = False


class ColumnBrief(_Base):
    kind: Literal["column"] = "column"
    #: where: [x, y] (each a value or a range), or "block": on one of the initial blocks
    at: tuple[Range, Range] | Literal["block"]
    height: Height | tuple[Height, Height] = Field(description="the top to reach, m above the table")
    #: the top counts within this of the height (below it); and within ``radius`` of the point in x-y
    tolerance: float = Field(default=0.02, ge=0.0, le=0.1)
    radius: float = Field(default=0.03, gt=0.0, le=0.2)


class CanopyBrief(_Base):
    kind: Literal["canopy"] = "canopy"
    #: the rectangle's centre x, y and its size x, y (values or ranges, each drawn on its own)
    center: tuple[Range, Range]
    size: tuple[Side | tuple[Side, Side], Side | tuple[Side, Side]]
    height: Height | tuple[Height, Height] = Field(description="the cover's top at least this high, m")
    tolerance: float = Field(default=0.02, ge=0.0, le=0.1)
    #: the share of the rectangle that must be covered
    coverage: float = Field(default=0.8, gt=0.0, le=1.0)
    #: > 0: the lowest material over a covered point at least this high (room under the canopy)
    open_below: float = Field(default=0.0, ge=0.0, le=0.5)


class BridgeBrief(_Base):
    kind: Literal["bridge"] = "bridge"
    #: > 0: the material between the blocks' facing sides must leave this much room under it somewhere on the line
    clearance: float = Field(default=0.0, ge=0.0, le=0.3)

    @model_validator(mode="after")
    def _two_blocks(self) -> BridgeBrief:
        blocks = self.scene.get("initial_blocks", (2, 2))
        if list(blocks) != [2, 2] and self.scene.get("block_positions") is None:
            raise ValueError(f"expected a bridge's scene with two initial blocks (initial_blocks [2, 2] or "
                             f"block_positions of two), got initial_blocks {list(blocks)}")
        self.scene.setdefault("initial_blocks", [2, 2])
        return self


class ShapeBrief(_Base):
    kind: Literal["shape"] = "shape"
    shape: str = Field(description=f"a shape of the library ({', '.join(SHAPES)}), 'boxes' with ``boxes`` or 'mesh' "
                       f"with ``mesh`` (may be left out with a mesh)")
    boxes: list[tuple[Finite, Finite, Finite, Finite, Finite, Finite]] | None = Field(default=None, max_length=64)
    #: a closed mesh file (STL, OBJ, PLY, GLB, OFF): relative to the brief file's folder, or absolute
    mesh: str | None = Field(default=None, min_length=1, max_length=1000)
    #: the mesh file's length unit
    units: Units = "m"
    #: centre: the mesh's x-y bounding box centred on the placement, its lowest point on the table; model: as is
    origin: Origin = "centre"
    at: tuple[Range, Range]
    yaw_deg: Range = 0.0
    iou: float = Field(default=0.8, gt=0.0, le=1.0)
    _target: TargetMesh | None = PrivateAttr(default=None)

    @model_validator(mode="before")
    @classmethod
    def _mesh_names_the_shape(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("mesh") is not None and "shape" not in data:
            return {**data, "shape": "mesh"}
        return data

    @model_validator(mode="after")
    def _known(self, info: ValidationInfo) -> ShapeBrief:
        if self.shape != "mesh" and (self.mesh is not None or "units" in self.model_fields_set
                                     or "origin" in self.model_fields_set):
            raise ValueError(f"expected mesh, units and origin only with shape 'mesh', got shape {self.shape!r}")
        if self.shape == "boxes":
            if not self.boxes:
                raise ValueError("expected boxes (centre x, y, z and size x, y, z each) with shape 'boxes', got none")
        elif self.shape == "mesh":
            if self.mesh is None or self.boxes is not None:
                raise ValueError("expected a mesh file (mesh) and no boxes with shape 'mesh', got "
                                 f"{'boxes' if self.boxes is not None else 'no mesh'}")
            base = (info.context or {}).get("base_dir")
            fx, fy = self.scene.get("field_size", _FIELD_SIZE)
            self._target = load_target(self.mesh, Path(base) if base is not None else None, units=self.units,
                                       origin=self.origin, field_size=(float(fx), float(fy)),
                                       volume_height=float(self.scene.get("volume_height", _VOLUME_HEIGHT)))
        elif self.shape not in SHAPES:
            raise ValueError(f"expected a shape of {sorted(SHAPES)}, 'boxes' or 'mesh', got {self.shape!r}")
        elif self.boxes is not None:
            raise ValueError(f"expected no boxes with the library shape {self.shape!r}, got {len(self.boxes)}")
        return self

    @property
    def target_mesh(self) -> TargetMesh | None:
        """The loaded mesh in the shape's frame (shape 'mesh'), else None."""
        return self._target

    def shape_boxes(self) -> tuple[tuple[float, ...], ...]:
        """The target's boxes in the shape's frame; () for a mesh."""
        if self.shape == "mesh":
            return ()
        return tuple(tuple(b) for b in self.boxes) if self.boxes else SHAPES[self.shape]


Brief = Annotated[ColumnBrief | CanopyBrief | BridgeBrief | ShapeBrief, Field(discriminator="kind")]
BRIEF_ADAPTER: TypeAdapter[Any] = TypeAdapter(Brief)
AnyBrief = ColumnBrief | CanopyBrief | BridgeBrief | ShapeBrief


def _draw(value: Any, rng: np.random.Generator) -> float:
    if isinstance(value, (tuple, list)):
        lo, hi = float(value[0]), float(value[1])
        return float(rng.uniform(min(lo, hi), max(lo, hi)))
    return float(value)


@dataclass(frozen=True)
class BlockAt:
    """An initial block: centre x, y, its top z, its size x, y and yaw (m, rad)."""

    x: float
    y: float
    top: float
    sx: float
    sy: float
    yaw: float = 0.0

    @property
    def half_diagonal(self) -> float:
        return 0.5 * math.hypot(self.sx, self.sy)

    def contains(self, x: np.ndarray, y: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which points (arrays of x, y) lie over the block's footprint grown by ``margin``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        u = c * (x - self.x) + s * (y - self.y)
        v = -s * (x - self.x) + c * (y - self.y)
        return (np.abs(u) <= self.sx / 2 + margin) & (np.abs(v) <= self.sy / 2 + margin)


@dataclass(frozen=True)
class Goal:
    """One concrete goal drawn from a brief: its family and the resolved parameters (m, rad)."""

    brief: AnyBrief
    kind: Kind
    #: column: (x, y, height); canopy: (x0, y0, x1, y1, height); bridge: (); shape: (x, y, yaw)
    params: tuple[float, ...]
    #: shape: the target boxes in the world (centre x, y, z, size x, y, z, yaw); others ()
    boxes: tuple[tuple[float, ...], ...] = ()
    #: the episode's initial blocks
    blocks: tuple[BlockAt, ...] = field(default=())
    #: shape from a mesh: the target mesh in the world (placed); else None
    mesh: TargetMesh | None = None

    def as_dict(self) -> dict[str, Any]:
        out = {"brief": self.brief.name, "kind": self.kind, "params": [round(v, 6) for v in self.params],
               "boxes": [[round(v, 6) for v in b] for b in self.boxes]}
        if self.mesh is not None:
            out["mesh"] = self.mesh.source
        return out


def blocks_of(blocks: list[Any]) -> tuple[BlockAt, ...]:
    """The reset's block dicts (``position``, ``size``, ``yaw``) as :class:`BlockAt`."""
    out = []
    for b in blocks:
        (x, y, z), (sx, sy, sz) = b["position"], b["size"]
        out.append(BlockAt(float(x), float(y), float(z) + float(sz) / 2, float(sx), float(sy),
                           float(b.get("yaw", 0.0))))
    return tuple(out)


def draw(brief: AnyBrief, rng: np.random.Generator, blocks: list[Any]) -> Goal:
    """A concrete goal of ``brief`` for an episode whose reset placed ``blocks`` (the reset's block dicts)."""
    bl = blocks_of(blocks)
    if isinstance(brief, ColumnBrief):
        h = _draw(brief.height, rng)
        if brief.at == "block":
            if not bl:
                raise ValueError(f"expected initial blocks for the column brief {brief.name!r} on a block, got none")
            b = bl[int(rng.integers(len(bl)))]
            x, y = b.x, b.y
        else:
            x, y = _draw(brief.at[0], rng), _draw(brief.at[1], rng)
        return Goal(brief, "column", (x, y, h), blocks=bl)
    if isinstance(brief, CanopyBrief):
        cx, cy = _draw(brief.center[0], rng), _draw(brief.center[1], rng)
        sx, sy = _draw(brief.size[0], rng), _draw(brief.size[1], rng)
        return Goal(brief, "canopy", (cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2, _draw(brief.height, rng)),
                    blocks=bl)
    if isinstance(brief, BridgeBrief):
        if len(bl) != 2:
            raise ValueError(f"expected two initial blocks for the bridge brief {brief.name!r}, got {len(bl)}")
        return Goal(brief, "bridge", (), blocks=bl)
    x, y = _draw(brief.at[0], rng), _draw(brief.at[1], rng)
    yaw = math.radians(_draw(brief.yaw_deg, rng))
    c, s = math.cos(yaw), math.sin(yaw)
    boxes = tuple((x + c * bx - s * by, y + s * bx + c * by, bz, sx, sy, sz, yaw)
                  for bx, by, bz, sx, sy, sz in brief.shape_boxes())
    mesh = brief.target_mesh.placed(x, y, yaw) if brief.target_mesh is not None else None
    return Goal(brief, "shape", (x, y, yaw), boxes=boxes, blocks=bl, mesh=mesh)
