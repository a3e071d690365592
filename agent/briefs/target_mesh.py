"""A shape brief's target given as a mesh file (issue 35): loaded with trimesh, validated, placed.

A shape brief may give ``"mesh": "arch.stl"`` instead of a library shape or boxes: STL, OBJ, PLY, GLB or OFF, a path
relative to the brief file's folder (or absolute). The brief is read where it is used -- by the client, the CLI or
the agent -- never by a service: no route of the instance manager or the geometry service takes a brief, so no
server ever opens a path a client names.

**The frame** is a shape's frame as for boxes (x, y centred on the placement ``at``, z from the table up):

* ``units`` -- the file's length unit (``m``, ``cm`` or ``mm``; Rhino models are often in mm), scaled to m;
* ``origin`` -- ``"centre"`` (the default): the mesh is re-centred, the centre of its x-y bounding box goes to the
  placement and its lowest point onto the table, so that where the designer modelled it in Rhino does not matter
  (the brief's ``at`` places it); ``"model"``: taken as is, the model's origin (0, 0, 0) at the placement on the
  table and its z the height above the table (nothing may lie below it).

**Validation** (:class:`MeshError`, one line: expected vs got, what to do): the file missing, of another format or
unreadable; empty; not a closed (watertight) volume; degenerate (thinner than the check's 1 cm rays in some
direction, or of no volume); too many faces; too big for the play field and volume after ``units``.

The target is a closed mesh; the checks read it by the same vertical rays as the built structure
(:func:`agent.briefs.geometry.columns`, with the winding number so that overlapping closed parts count once), so
that a mesh of a library shape's boxes is the same target as the library shape.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

#: the file types trimesh reads here (by suffix)
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".glb", ".off")
#: the units a mesh file may be in, as m per unit
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}
Units = Literal["m", "cm", "mm"]
Origin = Literal["centre", "model"]
#: the thinnest target (m) in x, y and z: the exact check's ray spacing (``checks.CHECK_RES``)
MIN_THICKNESS = 0.01
#: the most faces a target mesh may have (the rays test every face; a few thousand are plenty at 1 cm)
MAX_FACES = 50_000
#: the largest mesh file read (bytes)
MAX_BYTES = 64 * 2**20
#: how far (m) a model taken as is may reach below the table (export rounding)
BELOW_TABLE = 1e-4


class MeshError(ValueError):
    """A target mesh that is not one: one line, expected vs got and what to do."""


@dataclass(frozen=True, eq=False)
class TargetMesh:
    """A closed target mesh: ``vertices : (n, 3)`` (m), ``faces : (m, 3)``; ``source`` the file it came from (its
    full path). ``cache`` holds what the checks read off it per grid (the mesh never changes: read-only arrays)."""

    vertices: np.ndarray
    faces: np.ndarray
    source: str = ""
    cache: dict[Any, Any] = field(default_factory=dict, repr=False)

    @property
    def extents(self) -> tuple[float, float, float]:
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        return float(hi[0] - lo[0]), float(hi[1] - lo[1]), float(hi[2] - lo[2])

    def placed(self, x: float, y: float, yaw: float) -> TargetMesh:
        """The mesh in the world: turned by ``yaw`` (rad) about z and moved to ``(x, y)`` on the table."""
        c, s = math.cos(yaw), math.sin(yaw)
        v = self.vertices
        world = np.stack([x + c * v[:, 0] - s * v[:, 1], y + s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=1)
        world.setflags(write=False)
        return TargetMesh(world, self.faces, self.source)


def resolve(path: str, base: Path | None) -> Path:
    """``path`` as written in a brief: absolute, or relative to ``base`` (the brief file's folder; else the
    working directory)."""
    p = Path(path).expanduser()
    return p if p.is_absolute() else (base if base is not None else Path.cwd()) / p


def load_target(path: str, base: Path | None, *, units: Units = "m", origin: Origin = "centre",
                field_size: tuple[float, float] = (0.5, 0.5), volume_height: float = 0.5) -> TargetMesh:
    """The target mesh of a brief's ``mesh`` (see the module doc); a :class:`MeshError` when it is not one."""
    full = resolve(path, base)
    shown = repr(path) if str(full) == path else f"{path!r} ({full})"
    if full.suffix.lower() not in MESH_SUFFIXES:
        hint = "; export the model from Rhino as STL" if full.suffix.lower() == ".3dm" else ""
        raise MeshError(f"expected the mesh file {shown} to be one of {', '.join(s[1:].upper() for s in MESH_SUFFIXES)}"
                        f" (by its suffix), got {full.suffix or 'no suffix'!r}{hint}")
    try:
        stat = full.stat()
    except OSError as exc:
        raise MeshError(f"expected the mesh file {shown} to exist (a path relative to the brief file's folder, or "
                        f"absolute), got {type(exc).__name__}: {exc.strerror or exc}") from None
    if not full.is_file():
        raise MeshError(f"expected the mesh file {shown} to be a file, got a folder or a special file")
    if stat.st_size == 0:
        raise MeshError(f"expected the mesh file {shown} to hold a mesh, got an empty file (0 bytes); export it again")
    if stat.st_size > MAX_BYTES:
        raise MeshError(f"expected the mesh file {shown} to be at most {MAX_BYTES // 2**20} MiB, got "
                        f"{stat.st_size / 2**20:.0f} MiB; reduce the mesh")
    return _load(str(full), shown, stat.st_mtime_ns, stat.st_size, units, origin,
                 (float(field_size[0]), float(field_size[1])), float(volume_height))


@functools.lru_cache(maxsize=32)
def _load(full: str, shown: str, mtime_ns: int, size: int, units: Units, origin: Origin,
          field_size: tuple[float, float], volume_height: float) -> TargetMesh:
    """The validated target in the shape's frame (cached per file version and settings: library briefs are read
    often)."""
    import trimesh

    try:
        mesh = trimesh.load(full, force="mesh")
    except Exception as exc:  # trimesh raises what its readers raise: each is "unreadable" here
        text = " ".join(str(exc).split())[:120]
        raise MeshError(f"expected the mesh file {shown} to be a readable mesh, got {type(exc).__name__}: "
                        f"{text}; export it again (binary STL is safest)") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise MeshError(f"expected the mesh file {shown} to hold a mesh with faces, got none read (an empty or "
                        f"unreadable mesh); export the solid itself again (Rhino: Mesh, then Export Selected)")
    if not np.isfinite(mesh.vertices).all():
        raise MeshError(f"expected the mesh {shown} to have finite vertices, got NaN or infinite coordinates")
    if len(mesh.faces) > MAX_FACES:
        raise MeshError(f"expected the mesh {shown} to have at most {MAX_FACES} faces, got {len(mesh.faces)}; reduce "
                        f"it (Rhino: ReduceMesh; 1 cm detail is all the check reads)")
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise MeshError(f"expected the mesh {shown} to be a solid, got only degenerate faces (no area)")
    if not mesh.is_watertight:
        open_edges = _open_edges(mesh)
        raise MeshError(f"expected the mesh {shown} to be a closed (watertight) volume, got a surface with "
                        f"{open_edges} open or non-manifold edges; close it (Rhino: Cap, MeshRepair, or BooleanUnion "
                        f"of touching parts) and export it again")
    if not mesh.is_winding_consistent:
        raise MeshError(f"expected the mesh {shown} to have consistently oriented faces, got a closed surface with "
                        f"flipped faces; unify its normals (Rhino: UnifyMeshNormals) and export it again")
    scale = UNITS[units]
    v = np.asarray(mesh.vertices, dtype=np.float64) * scale
    volume = abs(float(mesh.volume)) * scale**3
    lo, hi = v.min(axis=0), v.max(axis=0)
    ext = hi - lo
    got = " x ".join(f"{e:.4g}" for e in ext) + f" m (units {units!r})"
    if ext.min() < MIN_THICKNESS or volume < MIN_THICKNESS**3:
        raise MeshError(f"expected the mesh {shown} to be a solid at least {MIN_THICKNESS * 100:.0f} cm thick in x, y "
                        f"and z (the check's rays are 1 cm apart), got a degenerate one of {got} and "
                        f"{volume * 1e6:.3g} cm^3")
    if origin == "centre":
        v = v - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    elif lo[2] < -BELOW_TABLE:
        raise MeshError(f"expected the mesh {shown} taken as is (origin 'model') to stand on the table (z >= 0), got "
                        f"its lowest point at z = {lo[2]:.4g} m; move it up or use origin 'centre'")
    reach = np.abs(v[:, :2]).max(axis=0)
    fits = (reach[0] <= field_size[0] / 2 + 1e-9 and reach[1] <= field_size[1] / 2 + 1e-9
            and float(v[:, 2].max()) <= volume_height + 1e-9)
    if not fits:
        hint = ""
        if units == "m" and ext.max() * UNITS["mm"] >= MIN_THICKNESS:
            hint = '; is the model in mm? then add "units": "mm"'
        where = "" if origin == "centre" else " from the placement"
        raise MeshError(f"expected the mesh {shown} to fit the play field ({field_size[0]:g} x {field_size[1]:g} m, "
                        f"{volume_height:g} m high){where}, got {got}, reaching {reach[0]:.4g} / {reach[1]:.4g} m in "
                        f"x / y from the placement and {float(v[:, 2].max()):.4g} m up{hint}")
    faces = np.asarray(mesh.faces, dtype=np.int64)
    v.setflags(write=False)
    faces.setflags(write=False)
    return TargetMesh(v, faces, full)


def _open_edges(mesh: Any) -> int:
    """Edges not shared by exactly two faces."""
    edges = np.sort(np.asarray(mesh.edges), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts != 2).sum())
