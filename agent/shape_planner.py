"""A beam search over partial builds for the shape briefs (issue 35; :class:`agent.planner.CemPlanner` hands a shape
brief to it).

The CEM plans one action at a time with candidates around the height map's most lacking cells; a shape brief's
target is a few 9 cm boxes, the segment's size, and what the scene lets one print beside another decides the build
(bench/results/issue35_shapes.md, measured on the printing scene):

* a segment lowered over a footprint that overlaps a neighbour by any amount lands on the neighbour's top: segments
  side by side on the table never overlap;
* the print tool must clear what stands beside the segment: the nozzle (12 mm radius) reaches 10 mm past the
  segment's outer bead, so a neighbour that rises above the layer being printed keeps :data:`NOZZLE_GAP` (11 mm
  printed, 10 mm did not), and the print head's underside stands 8 cm (the nozzle's length) over its tip, so
  whatever stands beside a segment's first layer must be lower than that: a segment printed before its neighbour
  is sunk :data:`LOW_DEPTH` (beside a first segment 8.0 or 8.3 cm high the next one printed, 8.5 cm and up never);
* initial blocks (9 cm) near the target keep the print head off the table beside them in the same way.

So the search's candidates are the target's slots (:func:`slots`: per box, the segment-sized cells of its
footprint, with the box's height and base in segments), each moved along the box's axis by :data:`OFFSETS` gaps;
:func:`depth_for` says how deep (or not yet: a slot may not rise above the level where a neighbour that still lacks
segments prints its next one), and a candidate is tried at the TCP yaws of :data:`TCP_YAWS` in turn (the print
head's corners) until one prints. Every trial is acted on the true model from the node's snapshot and scored by the
exact check's IoU; a round keeps the ``width`` best builds that raise their parent's IoU, one of each count of
segments per slot and IoU (to 3 decimals: a segment moved by a gap often reads as the same voxels), and the search
ends when a build meets the brief, none improves, or the brief's ``max_actions`` are spent. The best build's actions
are then acted through the env from the reset. A target given as a mesh has no boxes, so no slots: the CEM plans it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Protocol

from agent.envs import printing_api
from agent.plan_result import PlanResult


class PlannerHost(Protocol):
    """What the beam needs of its :class:`agent.planner.CemPlanner`: the env it plans on, and a replay of a plan
    from a seed's reset (the acts spent)."""

    env: Any

    def _replay(self, seed: int, brief: Any, result: PlanResult) -> int: ...

#: the least room (m) between a segment and a neighbour that rises above its first layer (the nozzle's radius less
#: half a bead, and a millimetre: 11 mm printed beside a neighbour, 10 mm did not)
NOZZLE_GAP = 0.011
#: how deep (m) a segment is sunk into what it stands on when nothing is printed beside it later (the least depth
#: that still meets what lies under it)
FULL_DEPTH = 0.003
#: how deep (m) a segment is sunk so that a neighbour can be printed beside it: its top 1 mm under the print head's
#: underside, which stands the nozzle's length (8 cm) over the tip (simulation.sim.ur10.NOZZLE_LENGTH)
LOW_DEPTH = 0.01
#: the TCP yaws (action units: 90 deg each) a candidate is tried at, in turn, until one prints
TCP_YAWS = (0.0, 0.5, -0.5, 1.0, -1.0)
#: a slot's placements: moved along its box's axis by these many gaps (:data:`NOZZLE_GAP`)
OFFSETS = (0, 1, -1, 2, -2)


@dataclass
class _Node:
    actions: list[list[float]]
    iou: float
    success: bool
    snapshot: int
    #: the segments placed in each slot
    counts: tuple[int, ...]


@dataclass(frozen=True)
class Slot:
    """A segment-sized cell of a target box's footprint: its centre (m), the box's yaw (rad), how many segments
    high the box is and at which segment's height it starts (a lintel's 2)."""

    x: float
    y: float
    yaw: float
    layers: int
    base: int = 0


def slots(goal: Any, segment: tuple[float, float, float]) -> list[Slot]:
    """The target's slots, box by box."""
    out = []
    for x, y, z, sx, sy, sz, yaw in goal.boxes:
        nu, nv = max(1, round(sx / segment[0])), max(1, round(sy / segment[1]))
        c, s = math.cos(yaw), math.sin(yaw)
        layers, base = max(1, round(sz / segment[2])), max(0, round((z - sz / 2) / segment[2]))
        for i, j in itertools.product(range(nu), range(nv)):
            u, v = (i - (nu - 1) / 2) * segment[0], (j - (nv - 1) / 2) * segment[1]
            out.append(Slot(x + c * u - s * v, y + s * u + c * v, yaw, layers, base))
    return out


def neighbours(cells: list[Slot], segment: tuple[float, float, float]) -> list[list[int]]:
    """Per slot, the slots beside it (centres half to one and a half segments apart)."""
    return [[m for m, b in enumerate(cells) if 0.5 * segment[0] <= math.hypot(a.x - b.x, a.y - b.y)
             <= 1.5 * segment[0]] for a in cells]


def depth_for(n: int, counts: tuple[int, ...], cells: list[Slot], near: list[list[int]]) -> float | None:
    """How deep slot ``n``'s next segment is sunk, None when it must wait. A slot beside it that still lacks
    segments will print its next one beside this one (its first layer at its level, in segments: the base and the
    segments placed), so this one may not stand above that level (None: the print head would meet it) and is
    sunk :data:`LOW_DEPTH` when it reaches it; else :data:`FULL_DEPTH`."""
    level = cells[n].base + counts[n]
    waiting = [cells[m].base + counts[m] for m in near[n] if counts[m] < cells[m].layers]
    if any(level > w for w in waiting):
        return None
    return LOW_DEPTH if level in waiting else FULL_DEPTH


def tries_at(cfg: Any, x: float, y: float, yaw: float, depth: float) -> list[list[float]]:
    """The actions that print a segment over ``(x, y)`` turned to ``yaw`` and sunk ``depth``, one per TCP yaw of
    :data:`TCP_YAWS` within the action's range."""
    from simulation.sim.printing_cell import action_into

    out = []
    for tcp_yaw in TCP_YAWS:
        # the candidate's world yaw is (a[5] - a[6]) * 90 deg (measured on printed segments); a cube repeats every 90
        turn = (tcp_yaw * math.pi / 2 - yaw + math.pi / 4) % (math.pi / 2) - math.pi / 4
        try:
            a = action_into(cfg, x, y, depth, turn)
        except ValueError:
            continue
        a[5] = tcp_yaw
        out.append(a)
    return out


class ShapeBeam:
    """See the module doc; ``planner`` the :class:`agent.planner.CemPlanner` whose env it plans on."""

    def __init__(self, planner: PlannerHost, width: int = 12) -> None:
        if width < 1:
            raise ValueError(f"expected a beam width >= 1, got {width}")
        self.planner, self.env, self.width = planner, planner.env, width

    def _call(self, command: str, args: dict[str, Any]) -> Any:
        return self.env.backend.call(command, args)

    def _act(self, action: list[float]) -> dict[str, Any]:
        reply = self._call(printing_api.STEP_COMMAND, {printing_api.ACTION_ARG: [float(v) for v in action]})
        return printing_api.parse_step(reply).as_info()

    def _placements(self, counts: tuple[int, ...]) -> list[tuple[int, list[list[float]]]]:
        """The placements of a build with ``counts`` segments per slot: each slot short of its layers, moved along its
        box's axis by each of :data:`OFFSETS` gaps, at :func:`depth_for`'s depth; ``(slot, actions)``."""
        out = []
        for n, cell in enumerate(self.cells):
            if counts[n] >= cell.layers:
                continue
            depth = depth_for(n, counts, self.cells, self.near)
            if depth is None:
                continue
            for k in OFFSETS:
                x, y = cell.x + math.cos(cell.yaw) * k * NOZZLE_GAP, cell.y + math.sin(cell.yaw) * k * NOZZLE_GAP
                tries = tries_at(self.env.scene_cfg, x, y, cell.yaw, depth)
                if tries:
                    out.append((n, tries))
        return out

    def _expand(self, node: _Node, out: PlanResult) -> list[tuple[float, bool, list[float], tuple[int, ...]]]:
        """Every placement tried from ``node`` (its TCP yaws in turn until one prints): ``(iou, success, action,
        counts)`` of those that printed."""
        children = []
        for n, tries in self._placements(node.counts):
            for a in tries:
                self._call("restore", {"snapshot": node.snapshot})
                info = self._act(a)
                out.simulated += 1
                if int(info.get("segment_count", 0)) <= len(node.actions):  # printed nothing
                    continue
                result = self.env.check_now(info)
                counts = tuple(c + (m == n) for m, c in enumerate(node.counts))
                children.append((float(result.details.get("iou", 0.0)), result.success, a, counts))
                break
        return children

    def plan(self, seed: int, brief: Any = None) -> PlanResult:

        env = self.env
        env.reset(seed=seed, options={"brief": brief} if brief is not None else None)
        goal = env.goal
        out = PlanResult()
        segment = tuple(env.scene_cfg.segment_size)
        self.cells = slots(goal, segment)
        self.near = neighbours(self.cells, segment)
        root = _Node([], 0.0, False, int(self._call("snapshot", {})["snapshot"]), (0,) * len(self.cells))
        beam, best = [root], root
        while not best.success and len(best.actions) < goal.brief.max_actions:
            found: list[tuple[float, bool, list[float], tuple[int, ...], _Node]] = []
            for node in beam:
                found += [(iou, ok, a, counts, node) for iou, ok, a, counts in self._expand(node, out)
                          if iou > node.iou + 1e-6]
            found.sort(key=lambda c: -c[0])
            kept: list[_Node] = []
            seen: set[tuple[tuple[int, ...], float]] = set()
            for iou, ok, a, counts, parent in found:  # one build of each slot count and IoU
                if (counts, round(iou, 3)) in seen:
                    continue
                seen.add((counts, round(iou, 3)))
                self._call("restore", {"snapshot": parent.snapshot})
                self._act(a)
                out.simulated += 1
                kept.append(_Node([*parent.actions, [round(float(v), 6) for v in a]], iou, ok,
                                  int(self._call("snapshot", {})["snapshot"]), counts))
                if len(kept) == self.width or ok:
                    break
            if not kept:
                break
            beam = kept
            best = max([best, *kept], key=lambda n: (n.success, n.iou))
        out.actions = best.actions
        out.simulated += self.planner._replay(seed, brief, out)
        play = out.info.get("play", {})
        out.success, out.distance = bool(play.get("brief_success")), float(play.get("brief_distance", 1.0))
        out.segments = int(play.get("final_segments", out.info.get("segment_count", 0)))
        return out
