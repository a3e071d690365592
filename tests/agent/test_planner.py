"""The planner on the true model (issue 35) over the instance manager: it builds a held-out column through
``snapshot`` / ``restore`` calls (validated by the manager against the scene's spec), spends more simulated
actions than it commits, and leaves the scene as its committed actions alone would; the scripted baselines per
family play the same env; ``restore`` of an unknown id is a 422-free InvalidInput reply, not a dead worker. On
several instances (helpers) the planner makes the plan of one -- the same candidates, scores and committed actions,
in process taking turns and over HTTP in parallel threads -- and refuses instances that diverge."""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import httpx
import numpy as np
import pytest

from agent.baselines import RandomPolicy
from agent.envs.goal_printing import PrintingGoalEnv
from agent.goal_baselines import BriefOracle, brief_rows, summary, wilson
from agent.planner import CemPlanner, InstancesDiverged
from tests.agent.conftest import TOKEN

CONFIG = {"material": "rigid", "initial_blocks": [1, 1]}


def test_the_planner_builds_a_held_out_column_over_http(manager_url: str) -> None:
    env = cast(PrintingGoalEnv, gym.make("deepbuilder/PrintingGoal-v0", manager_url=manager_url, token=TOKEN,
                                         session="planner", briefs="column-heldout", config=CONFIG).unwrapped)
    try:
        result = CemPlanner(env, population=4, iterations=1, seed=0).plan(100_000)
        assert result.success and result.distance == 0
        assert result.simulated == len(result.actions) * 5  # 4 trials and the committed act each
        assert result.segments >= 2
        # the committed actions alone, replayed from the same reset, build the same structure
        built = env.backend.call("state", {})
        env.reset(seed=100_000)
        for a in result.actions:
            env.step(np.asarray(a, dtype=np.float32))
        again = env.backend.call("state", {})
        # the same structure, to manifold3d's rounding: a union reached after other trials on the same solids is
        # evaluated along another CSG history (1e-10 m^3, 2e-8 m here); a restore itself replays bit for bit
        # (tests/scenes/test_printing_snapshot.py)
        np.testing.assert_allclose([g["volume"] for g in again["segments"]], [g["volume"] for g in built["segments"]],
                                   rtol=1e-6)
        assert abs(again["height_after"] - built["height_after"]) < 1e-6
        backend: Any = env.backend
        resp = httpx.post(f"{manager_url}/instances/{backend.instance_id}/call",
                          headers={"Authorization": f"Bearer {TOKEN}"},
                          json={"command": "restore", "args": {"snapshot": -1}})
        assert resp.status_code == 422  # the spec's bound, before the worker
    finally:
        env.close()


def test_scripted_and_random_baselines_per_family() -> None:
    env = cast(PrintingGoalEnv, gym.make("deepbuilder/PrintingGoalLocal-v0", briefs="column-on-block,bridge",
                                         config={"material": "rigid"}).unwrapped)
    try:
        from agent import briefs

        chosen = briefs.select("column-on-block")
        rows = brief_rows(env, BriefOracle(env.scene_cfg), [100_000, 100_001], chosen)
        rows += brief_rows(env, RandomPolicy(7, 0), [100_000], chosen)
    finally:
        env.close()
    table = {r["policy"]: r for r in summary(rows)}
    assert table["scripted"]["success"] == 1.0 and table["scripted"]["actions"] <= 4
    assert table["random"]["success"] == 0.0 and table["random"]["actions"] == 12  # the env's: the longest brief's
    lo, hi = wilson(2, 2)
    assert 0.3 < lo < 1.0 == hi


def _goal_env(brief: str) -> PrintingGoalEnv:
    return cast(PrintingGoalEnv, gym.make("deepbuilder/PrintingGoalLocal-v0", briefs=brief,
                                          config={"material": "ninjaflex"}).unwrapped)


def test_the_exact_check_scores_a_canopy_whose_goal_vectors_are_met() -> None:
    env = _goal_env("canopy-heldout")
    try:
        # the goal vectors alone: the map's cell centres are met, the rectangle's edges bare (66 % of 80 %)
        old = CemPlanner(env, score="goal", restarts=0).plan(100_000)
        assert not old.success and old.info["goal_distance"] == 0 and old.distance > 0.1
        new = CemPlanner(env).plan(100_000)
        assert new.success and new.attempts == 1 and new.distance == 0
        assert new.simulated == len(new.actions) * 17  # 2 rounds of 8 trials and the committed act each
        assert env.check_now(new.info).success
    finally:
        env.close()


def test_a_failed_bridge_plan_restarts_from_the_reset_and_leaves_its_best() -> None:
    env = _goal_env("bridge")
    try:
        once = CemPlanner(env, restarts=0).plan(100_007)
        assert not once.success and once.attempts == 1
        again = CemPlanner(env).plan(100_007)
        assert again.success and again.attempts == 2 and again.simulated > once.simulated
        assert env.check_now(again.info).success  # the env holds the plan that met the brief
        # both attempts fail: the better one, the first, is acted again and the env holds it
        best = CemPlanner(env, restarts=1).plan(100_008)
        assert not best.success and best.attempts == 2
        assert env.check_now(best.info).distance == pytest.approx(best.distance)
        assert best.info["play"]["final_segments"] == best.segments
    finally:
        env.close()


def _same_plan(one: Any, many: Any) -> None:
    """The same plan: every round's candidates and scores bit for bit, the committed actions, the counts."""
    assert len(one.rounds) == len(many.rounds) > 0
    for (c1, s1), (c2, s2) in zip(one.rounds, many.rounds, strict=True):
        np.testing.assert_array_equal(c1, c2)
        assert s1 == s2
    assert one.actions == many.actions
    assert (one.success, one.distance, one.simulated, one.segments, one.attempts) == \
        (many.success, many.distance, many.simulated, many.segments, many.attempts)


def test_two_instances_in_process_make_the_plan_of_one() -> None:
    envs = [_goal_env("canopy-heldout") for _ in range(3)]
    try:
        one = CemPlanner(envs[0], seed=3).plan(100_000)
        with CemPlanner(envs[1], seed=3, helpers=[envs[2]]) as two:
            assert not two.parallel  # in this process the scenes take turns (pybullet holds the GIL)
            many = two.plan(100_000)
        _same_plan(one, many)
        assert many.success and one.mirrored == 0 and many.mirrored == len(many.actions)
        # the helper holds what the env holds: every committed action was acted on it too
        built, mirror = envs[1].backend.call("state", {}), envs[2].backend.call("state", {})
        assert [g["volume"] for g in mirror["segments"]] == [g["volume"] for g in built["segments"]]
    finally:
        for e in envs:
            e.close()


def test_instances_that_diverge_are_refused() -> None:
    env, other, small = _goal_env("canopy-heldout"), _goal_env("canopy-heldout"), _goal_env("canopy-small")
    rigid = cast(PrintingGoalEnv, gym.make("deepbuilder/PrintingGoalLocal-v0", briefs="canopy-heldout",
                                           config={"material": "rigid"}).unwrapped)
    try:
        with pytest.raises(ValueError, match="scene config"):
            CemPlanner(env, helpers=[rigid])
        with pytest.raises(ValueError, match="scenes of their own"):
            CemPlanner(env, helpers=[env])
        with pytest.raises(InstancesDiverged, match=r"after the reset of seed 100000.*desired_goal"):
            CemPlanner(env, helpers=[small]).plan(100_000)
        # a helper that was acted on besides the plan: the next commit's replies differ
        planner = CemPlanner(env, helpers=[other])
        steps = []
        for e, x in ((env, 0.0), (other, 0.5)):
            e.reset(seed=100_000)
            steps.append(tuple(e.step(np.array([x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32))))
        with pytest.raises(InstancesDiverged, match=r"instance 1 .*different in the built height map"):
            planner._agree(steps, "after committed action 1")
    finally:
        for e in (env, other, small, rigid):
            e.close()


def test_two_instances_over_http_in_parallel_make_the_plan_of_one_in_process(manager_url: str) -> None:
    def make(session: str) -> PrintingGoalEnv:
        return cast(PrintingGoalEnv, gym.make("deepbuilder/PrintingGoal-v0", manager_url=manager_url, token=TOKEN,
                                              session=session, briefs="column-heldout", config=CONFIG).unwrapped)

    local = cast(PrintingGoalEnv, gym.make("deepbuilder/PrintingGoalLocal-v0", briefs="column-heldout",
                                           config=CONFIG).unwrapped)
    envs = [make("planner-a"), make("planner-b")]
    try:
        one = CemPlanner(local, population=4, iterations=1, seed=0).plan(100_000)
        with CemPlanner(envs[0], population=4, iterations=1, seed=0, helpers=envs[1:]) as two:
            assert two.parallel  # a worker process each: the threads wait on their sockets
            many = two.plan(100_000)
        _same_plan(one, many)
        assert many.success and many.mirrored == len(many.actions)
    finally:
        local.close()
        for e in envs:
            e.close()


def test_the_shape_beam_sinks_a_segment_that_a_neighbour_will_be_printed_beside() -> None:
    from agent import briefs
    from agent.briefs.models import draw
    from agent.shape_planner import FULL_DEPTH, LOW_DEPTH, depth_for, neighbours, slots

    seg = (0.09, 0.09, 0.09)
    for name, layers, bases in (("shape-wall", [1, 1, 1], [0, 0, 0]), ("shape-stair", [1, 2, 3], [0, 0, 0]),
                                ("shape-arch-heldout", [2, 2, 1, 1, 1], [0, 0, 2, 2, 2])):
        goal = draw(briefs.load(name), np.random.default_rng(0), [])
        cells = slots(goal, seg)
        assert [c.layers for c in cells] == layers and [c.base for c in cells] == bases
    wall = slots(draw(briefs.load("shape-wall"), np.random.default_rng(0), []), seg)
    near = neighbours(wall, seg)
    assert near == [[1], [0, 2], [1]]
    assert depth_for(1, (0, 0, 0), wall, near) == LOW_DEPTH  # a side is printed beside it later: 1 cm under the head
    assert depth_for(0, (0, 1, 0), wall, near) == FULL_DEPTH  # nothing is printed beside it later
    stair = slots(draw(briefs.load("shape-stair"), np.random.default_rng(0), []), seg)
    near = neighbours(stair, seg)
    # the third step may not stand above the second's next layer while the second still lacks it (the head would
    # meet it when that layer is printed); level with it, it is sunk
    assert depth_for(2, (1, 1, 2), stair, near) is None
    assert depth_for(1, (1, 1, 1), stair, near) == LOW_DEPTH
    assert depth_for(2, (1, 2, 2), stair, near) == FULL_DEPTH  # the second is done


def test_the_beam_builds_a_wall_that_the_cem_does_not() -> None:
    env = _goal_env("shape-wall")
    try:
        cem = CemPlanner(env, restarts=0, beam=0).plan(100_017)
        assert not cem.success and cem.distance > 0.1
        beam = CemPlanner(env).plan(100_017)
        assert beam.success and beam.distance == 0 and beam.segments == 3 and len(beam.actions) == 3
        assert env.check_now(beam.info).success  # the env holds the plan's build
        assert env.check_now(beam.info).details["iou"] >= 0.8
        assert beam.simulated > 3 * len(beam.actions)  # the trials and the replay of the best build
    finally:
        env.close()
