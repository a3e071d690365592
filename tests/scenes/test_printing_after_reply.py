"""Issue 34's cuts of the printed act, each held to what it replaced: the scene's ``after_reply`` (the worker's call
once a reply is sent) changes no reply, in-process callers that never call it get the same replies, and the cell's
state body is the structure's mesh whenever the cell is used; ``Cell.is_valid`` answers as ``check(q).free``; the
cluster system's neighbour queries find the particles a tree over all of them finds."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial import cKDTree

from simulation.planning.home import bisection_order
from simulation.sim.deformation import LINK_TOLERANCE
from simulation.sim.printing_cell import action_at
from simulation.worker.scenes.base import NoArgs
from simulation.worker.scenes.printing import PrintingConfig, PrintingScene
from simulation.worker.scenes.printing_spec import ActArgs, ResetArgs


def _untimed(reply: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in reply.items() if k != "time_s"}
    out["plan"] = {k: v for k, v in out["plan"].items() if k != "seconds"}
    return out


def _column(scene: PrintingScene, after_reply: bool, prints: int = 4) -> list[dict[str, Any]]:
    """A column on the first block and a few random actions, with or without ``after_reply`` after each call."""
    cfg = scene.cfg
    start = scene.reset(ResetArgs(seed=3))
    x, y, _ = start["blocks"][0]["position"]
    top = start["blocks"][0]["size"][2]
    actions = []
    for _ in range(prints):
        actions.append(action_at(cfg, x, y, top + cfg.segment_size[2] / 2 - 0.01))
        top += cfg.segment_size[2] * 0.8
    actions += np.random.default_rng(1).uniform(-1, 1, (4, 7)).tolist()
    replies = []
    for a in actions:
        replies.append(_untimed(scene.act(ActArgs(action=a, waypoints=True))))
        if after_reply:
            scene.after_reply()
    return replies


def _state_body_is_the_mesh(scene: PrintingScene) -> None:
    """The cell (as used) holds one state body, made from the structure's mesh as it is now."""
    pcell = scene.pcell
    assert len(pcell.cell.dynamic_bodies) == 1
    v, f = scene.structure.mesh()
    assert pcell._state is not None
    assert np.array_equal(pcell._state[0], v) and np.array_equal(pcell._state[1], f)


def test_after_reply_changes_no_reply_and_the_cell_follows(tmp_path: Path) -> None:
    cfg = PrintingConfig(encoder="heights16")
    runs = []
    for after in (False, True):
        scene = PrintingScene(cfg, tmp_path / str(after))
        try:
            runs.append(_column(scene, after))
            assert sum(r["printable"] for r in runs[-1]) >= 2  # the column really printed
            _state_body_is_the_mesh(scene)
            mesh = scene.state_mesh(NoArgs())
            assert len(mesh["faces"]) == len(scene.structure.mesh()[1])
        finally:
            scene.close()
    assert runs[0] == runs[1]


@pytest.fixture
def started(tmp_path: Path) -> Iterator[tuple[PrintingScene, float, float, float]]:
    """A scene without an encoder after ``reset(seed=3)``: it, and the first block's x, y and top (m)."""
    scene = PrintingScene(PrintingConfig(encoder="none"), tmp_path)
    try:
        start = scene.reset(ResetArgs(seed=3))
        x, y, _ = start["blocks"][0]["position"]
        yield scene, x, y, start["blocks"][0]["size"][2]
    finally:
        scene.close()


def _on_top(scene: PrintingScene, x: float, y: float, top: float) -> list[float]:
    return action_at(scene.cfg, x, y, top + scene.cfg.segment_size[2] / 2 - 0.01)


def test_a_printed_act_leaves_the_mesh_to_the_cells_next_use(started: tuple) -> None:
    scene, x, y, top = started
    a = _on_top(scene, x, y, top)
    info = scene.act(ActArgs(action=a))
    assert info["printable"] and scene._state_mesh_pending
    _state_body_is_the_mesh(scene)  # taken on the cell's use
    assert not scene._state_mesh_pending
    scene.act(ActArgs(action=a))
    scene.after_reply()
    assert not scene._state_mesh_pending and scene.act(ActArgs(action=a))["time_s"]["state_mesh"] < 1e-3


def test_is_valid_answers_as_check(started: tuple) -> None:
    scene, x, y, _ = started
    cell = scene.pcell.cell
    home = np.asarray(scene.pcell.spec.home)
    rng = np.random.default_rng(0)
    targets = [scene.pcell.resolve(np.asarray(action_at(scene.cfg, x, y, 0.1))).joints]
    targets += [home + rng.uniform(-2.0, 2.0, 6) for _ in range(6)]
    seen = set()
    for q in targets:
        assert q is not None
        for k in bisection_order(40):
            c = home + (q - home) * (k / 40)
            free = cell.check(c).free
            seen.add(free)
            assert cell.is_valid(c) == free
            assert cell.is_valid(list(c)) == free  # a sequence as well as an array
    assert seen == {True, False}


def test_neighbour_queries_find_what_a_tree_over_all_particles_finds(started: tuple) -> None:
    scene, x, y, top = started
    for _ in range(3):
        top = scene.act(ActArgs(action=_on_top(scene, x, y, top)))["height_after"]
    system = scene.structure.system
    everything = system._s.x
    rng = np.random.default_rng(2)
    for r in (0.004, 0.015, 0.03):
        for centre in everything[rng.integers(0, len(everything), 5)]:
            pts = centre + rng.uniform(-0.02, 0.02, (40, 3))
            found = cKDTree(everything).query_ball_point(pts, r=r)
            want = np.unique(np.concatenate([np.asarray(f, dtype=np.int64) for f in found]))
            assert np.array_equal(system._near_points(pts, r), want)
            d, _ = cKDTree(pts).query(everything, distance_upper_bound=r + LINK_TOLERANCE)
            lo, hi = pts.min(axis=0) - r, pts.max(axis=0) + r
            in_box = np.all((everything >= lo) & (everything <= hi), axis=1)
            assert np.array_equal(system._near_probes(pts, r), np.flatnonzero(in_box & np.isfinite(d)))
    assert len(system._near_points(everything[:1] + 10.0, 0.01)) == 0
