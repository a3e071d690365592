"""What a printing episode built, seen as structures: which printed segments stand on the initial blocks, how much
of the print lies inside the play field, and the tallest connected structure on the field (issue 30).

"Segments printed anywhere" pays a fixed pattern as well as a policy that reads where the blocks stand (a column
at the action box's corner, half of it outside the field, counts as much as a tower on a block). These measures
tell them apart:

* **contacts**: a printed segment touches what it was printed on (printability embeds it 1 mm, so the solids
  overlap by a volume); two parts whose solids overlap by more than :data:`CONTACT_VOLUME` are connected, tested
  when the later one is printed, on the solids as they are then (after the deformation: a sagging column's next
  segment is printed on where its top is now, not where it was printed). The parts are the initial blocks and the
  printed segments; the table is no part, so two columns standing side by side on the table are two structures.
* a segment is **on the structure** when its connected component holds an initial block (printed on a block, or
  on a segment connected to one), else **on the table** (seeded there, with permission to seed).
* **inside the field**: the part of a segment's volume within the play field's prism (the field's x-y extent,
  z >= 0); only what is inside counts toward a structure's height and covered area.
* the **tallest structure**: of the components clipped to the field, the one with the highest point; its height
  (m above the table), its covered area (the paper's: its shadow less its footprint, m^2), its segments and
  whether it stands on a block.

Lengths in m, areas in m^2, volumes in m^3. :class:`Contacts` is kept per episode and grows by one segment a print
(its overlaps are tested against the parts whose bounding boxes meet the new one's, so a print costs a few
boolean intersections, not a pass over every pair).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import manifold3d as m3d
import numpy as np

from geometry_service.lib import StateMeasures, measure_state
from geometry_service.lib.mesh import box

#: two parts whose solids overlap by more than this volume (m^3, 1 mm x 1 cm x 1 cm) touch
CONTACT_VOLUME = 1e-7
#: bounding boxes are grown by this much (m) before the exact overlap test
BOX_MARGIN = 1e-3
#: vertices this close (m) below a structure's highest one make its top
TOP_BAND = 1e-3


@dataclass(frozen=True)
class BuildMeasures:
    """See the module doc. ``tallest_*``: of the tallest connected structure inside the field (all 0 when the
    field holds nothing)."""

    segments_on_structure: int
    segments_on_table: int
    volume_inside: float
    volume_outside: float
    tallest_height: float
    tallest_covered_area: float
    tallest_segments: int
    tallest_on_block: bool
    tallest_top: tuple[float, float, float]
    #: per initial block, the highest point (x, y, z) of the structure standing on it (the block's own top centre
    #: when nothing was printed on it): where the sensing would find each structure's tip
    block_tops: tuple[tuple[float, float, float], ...] = ()
    #: the last printed segment's volume outside the field over its volume (0 before the first print): what a
    #: reward that pays only for the field charges for the print that made these measures
    segment_outside_share: float = 0.0

    @property
    def outside_share(self) -> float:
        """The printed volume outside the field over all printed volume (0 when nothing printed)."""
        total = self.volume_inside + self.volume_outside
        return self.volume_outside / total if total > 0 else 0.0

    def as_dict(self) -> dict[str, float | int | bool | list[float] | list[list[float]]]:
        return {"segments_on_structure": self.segments_on_structure, "segments_on_table": self.segments_on_table,
                "volume_inside": self.volume_inside, "volume_outside": self.volume_outside,
                "outside_share": self.outside_share, "tallest_height": self.tallest_height,
                "tallest_covered_area": self.tallest_covered_area, "tallest_segments": self.tallest_segments,
                "tallest_on_block": self.tallest_on_block, "tallest_top": list(self.tallest_top),
                "block_tops": [list(t) for t in self.block_tops], "segment_outside_share": self.segment_outside_share}


@dataclass
class Contacts:
    """The parts of one episode (blocks first, then segments in print order) and which of them touch.

    ``field_lo``, ``field_hi`` : (2,) the play field's x-y corners (m).
    """

    field_lo: np.ndarray
    field_hi: np.ndarray
    blocks: int = 0
    solids: list[m3d.Manifold] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)  # (2, 3) each
    parent: list[int] = field(default_factory=list)
    inside: list[float] = field(default_factory=list)  # per segment: its volume inside the field
    outside: list[float] = field(default_factory=list)
    #: the last :meth:`measures`' figures per component, by its parts and their solids (held, so that their ids
    #: stay theirs): a component whose solids are the same objects is not united and measured again (issue 34)
    _measured: dict[tuple[int, ...], tuple[tuple[m3d.Manifold, ...], tuple[float, float, float] | None,
                                           StateMeasures | None]] = field(default_factory=dict, init=False,
                                                                          repr=False, compare=False)

    @classmethod
    def start(cls, blocks: list[m3d.Manifold], field_center: tuple[float, float], field_size: tuple[float, float]
              ) -> Contacts:
        """The contacts of the initial blocks (solids in the world frame) on a field of ``field_size`` (x, y, m)
        around ``field_center``. Blocks never touch one another (the scene keeps them apart), but are tested too."""
        c, s = np.asarray(field_center, float), np.asarray(field_size, float)
        out = cls(c - s / 2, c + s / 2)
        for solid in blocks:
            out._add(solid)
        out.blocks = len(blocks)
        return out

    def _find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def _add(self, solid: m3d.Manifold) -> int:
        k = len(self.solids)
        bb = np.asarray(solid.bounding_box(), dtype=float).reshape(2, 3)
        self.solids.append(solid)
        self.boxes.append(bb)
        self.parent.append(k)
        for j in range(k):
            other = self.boxes[j]
            if np.any(bb[0] > other[1] + BOX_MARGIN) or np.any(other[0] > bb[1] + BOX_MARGIN):
                continue
            if (solid ^ self.solids[j]).volume() > CONTACT_VOLUME:
                self.parent[self._find(k)] = self._find(j)
        return k

    def add_segment(self, solid: m3d.Manifold, others_now: list[m3d.Manifold] | None = None) -> None:
        """A printed segment's solid (world frame) and, where the deformation moved them, every earlier segment's
        solid as it is now (in print order): the contact is tested against what the segment was printed on."""
        if others_now is not None:
            if len(others_now) != len(self.solids) - self.blocks:
                raise ValueError(f"expected {len(self.solids) - self.blocks} earlier segment solids, got "
                                 f"{len(others_now)}")
            for k, now in enumerate(others_now, start=self.blocks):
                if now is not self.solids[k]:
                    self.solids[k] = now
                    self.boxes[k] = np.asarray(now.bounding_box(), dtype=float).reshape(2, 3)
        self._add(solid)
        volume = float(solid.volume())
        inside = float((solid ^ self._field_prism(solid)).volume())
        self.inside.append(min(inside, volume))
        self.outside.append(max(0.0, volume - inside))

    def _field_prism(self, solid: m3d.Manifold) -> m3d.Manifold:
        """The field's x-y extent from 1 m below the table to 1 m above ``solid``: inside is a matter of x and y
        only (a segment that sags a fraction of a millimetre into the table stays inside)."""
        top = float(np.asarray(solid.bounding_box())[5]) + 1.0
        size = (*(self.field_hi - self.field_lo), top + 1.0)
        frame = np.eye(4)
        frame[:3, 3] = [*((self.field_lo + self.field_hi) / 2), (top - 1.0) / 2]
        return box(size, frame)

    def components(self) -> dict[int, list[int]]:
        """Root part -> the parts of its connected component (indices into ``solids``)."""
        out: dict[int, list[int]] = {}
        for i in range(len(self.solids)):
            out.setdefault(self._find(i), []).append(i)
        return out

    def measures(self, segments_now: list[m3d.Manifold]) -> BuildMeasures:
        """The measures of the episode so far; ``segments_now`` : every printed segment's solid as it is now
        (after deformation), in print order (the blocks are fixed)."""
        if len(segments_now) != len(self.solids) - self.blocks:
            raise ValueError(f"expected {len(self.solids) - self.blocks} segment solids, got {len(segments_now)}")
        now = self.solids[: self.blocks] + list(segments_now)
        on_structure = on_table = 0
        best: tuple[float, float, int, bool, tuple[float, float, float]] = (0.0, 0.0, 0, False, (0.0, 0.0, 0.0))
        tops: dict[int, tuple[float, float, float]] = {}
        measured = {}
        for parts in self.components().values():
            has_block = any(i < self.blocks for i in parts)
            segments = sum(1 for i in parts if i >= self.blocks)
            if has_block:
                on_structure += segments
            else:
                on_table += segments
            solids = tuple(now[i] for i in parts)
            key = (*parts, *map(id, solids))
            hit = self._measured.get(key)
            if hit is not None and all(a is b for a, b in zip(hit[0], solids, strict=True)):
                _, top, m = hit
            else:
                top, m = self._measure_component(solids, has_block)
            measured[key] = (solids, top, m)
            if top is not None:
                tops.update({i: top for i in parts if i < self.blocks})
            if m is None:
                continue
            if m.height > best[0]:
                best = (m.height, m.covered_area, segments, has_block, m.highest_point)
        self._measured = measured
        last = self.inside[-1] + self.outside[-1] if self.inside else 0.0
        return BuildMeasures(on_structure, on_table, float(sum(self.inside)), float(sum(self.outside)), *best,
                             block_tops=tuple(tops[i] for i in range(self.blocks)),
                             segment_outside_share=self.outside[-1] / last if last > 0 else 0.0)

    def _measure_component(self, solids: tuple[m3d.Manifold, ...], has_block: bool
                           ) -> tuple[tuple[float, float, float] | None, StateMeasures | None]:
        """A component's top (where it holds a block, else None) and the measures of it clipped to the field (None
        where nothing of it lies inside)."""
        shape = m3d.Manifold.batch_boolean(list(solids), m3d.OpType.Add) if len(solids) > 1 else solids[0]
        top = _highest_point(shape) if has_block else None
        clipped = shape ^ self._field_prism(shape)
        return top, None if clipped.is_empty() else measure_state(clipped, ground_z=0.0)


def _highest_point(solid: m3d.Manifold) -> tuple[float, float, float]:
    """The top of ``solid`` (m): the mean x, y of its vertices within :data:`TOP_BAND` of the highest, and that
    height (a flat top's centre, not one of its corners)."""
    v = np.asarray(solid.to_mesh().vert_properties)[:, :3]
    z = float(v[:, 2].max())
    top = v[v[:, 2] >= z - TOP_BAND]
    return float(top[:, 0].mean()), float(top[:, 1].mean()), z
