"""Each term of the paper's reward shaping, with the text's direction (nearer earns more)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from agent.envs.scene_api import StepInfo, parse_step
from agent.rewards import (
    PAPER,
    RewardParams,
    control_reward,
    make_reward_fn,
    nearer_is_better,
    proximity_reward,
    shaped_reward,
)


def info(**kw: object) -> StepInfo:
    base: dict = {
        "height_field": np.zeros((12, 12)),
        "tower_height": 0.08,
        "collision": None,
        "tcp_tip_distance": 10.0,
        "tcp_block_distance": 10.0,
        "tcp_block_angle": 10.0,
    }
    base.update(kw)
    return StepInfo(**base)


def test_collision_gives_the_penalty_and_nothing_else() -> None:
    # every positive term at its best: a collision still gives exactly -0.25
    t = shaped_reward(info(collision="self", tcp_tip_distance=0.0, tcp_block_distance=0.0, tcp_block_angle=0.0,
                           grew=True))
    assert t.total == pytest.approx(-0.25)
    assert (t.proximity, t.control, t.growth, t.collapse, t.stuck) == (0.0, 0.0, 0.0, 0.0, 0.0)
    for cls in ("self", "static", "dynamic"):
        assert shaped_reward(info(collision=cls)).total == pytest.approx(-0.25)
    assert shaped_reward(info(collision="none")).total == pytest.approx(0.0)


def test_unreachable_pose_gets_the_collision_penalty() -> None:
    # the paper: "If the action pose cannot be reached the action is discarded, a negative reward is given"
    t = shaped_reward(info(collision="none", reachable=False, tcp_tip_distance=0.0))
    assert t.total == pytest.approx(-0.25) and t.proximity == 0.0


@pytest.mark.parametrize(("d", "expected"), [(0.0, 0.15), (0.12, 0.15), (0.46, 0.075), (0.8, 0.0), (3.0, 0.0)])
def test_proximity_nearer_earns_more(d: float, expected: float) -> None:
    assert proximity_reward(d) == pytest.approx(expected)
    assert shaped_reward(info(tcp_tip_distance=d)).proximity == pytest.approx(expected)


def test_proximity_is_monotone_decreasing() -> None:
    values = [proximity_reward(d) for d in np.linspace(0.0, 1.0, 50)]
    assert all(a >= b for a, b in itertools.pairwise(values))
    assert values[0] > values[-1]


def test_control_is_the_mean_of_distance_and_angle_terms() -> None:
    assert control_reward(0.12, 0.3) == pytest.approx(0.15)
    assert control_reward(0.4, 0.8) == pytest.approx(0.0)
    assert control_reward(0.12, 0.8) == pytest.approx(0.075)  # distance term only
    assert control_reward(0.4, 0.3) == pytest.approx(0.075)  # angle term only
    assert control_reward(0.26, 0.55) == pytest.approx(0.075)  # both halfway
    assert shaped_reward(info(tcp_block_distance=0.12, tcp_block_angle=0.3)).control == pytest.approx(0.15)


def test_collapse_stuck_growth() -> None:
    assert shaped_reward(info(collapsed=True)).collapse == pytest.approx(-0.05)
    assert shaped_reward(info(collapsed=True)).total == pytest.approx(-0.05)
    assert shaped_reward(info(stuck=True)).stuck == pytest.approx(-0.05)
    assert shaped_reward(info(grew=True)).growth == pytest.approx(0.7)
    assert shaped_reward(info()).total == pytest.approx(0.0)


def test_range_is_minus_quarter_to_one() -> None:
    best = shaped_reward(info(tcp_tip_distance=0.1, tcp_block_distance=0.1, tcp_block_angle=0.1, grew=True))
    assert best.total == pytest.approx(1.0)
    worst_free = shaped_reward(info(collapsed=True, stuck=True))
    assert worst_free.total == pytest.approx(-0.1)
    assert shaped_reward(info(collision="static")).total == pytest.approx(-0.25)


def test_terms_sum_to_total() -> None:
    t = shaped_reward(info(tcp_tip_distance=0.3, tcp_block_distance=0.2, tcp_block_angle=0.5, stuck=True))
    assert t.total == pytest.approx(t.proximity + t.control + t.stuck + t.collapse + t.growth)


def test_replaceable_constants() -> None:
    fn = make_reward_fn(RewardParams(growth=2.0, collision=-1.0))
    assert fn(info(grew=True)).growth == pytest.approx(2.0)
    assert fn(info(collision="self")).total == pytest.approx(-1.0)
    assert PAPER.growth == 0.7


def test_bad_range_is_refused() -> None:
    with pytest.raises(ValueError, match="d_max > d_min"):
        nearer_is_better(0.5, 0.8, 0.12, 0.15)


def test_parse_step_maps_the_scene_reply() -> None:
    reply = {
        "height_field": np.arange(144.0).tolist(),
        "tower_height_after": 0.16,
        "tower_height_before": 0.08,
        "collision": "none",
        "reachable": True,
        "tcp_pose": {"position": [0.1, 0.2, 0.3], "quaternion": [0.0, 0.0, 0.0, 1.0]},
        "time_s": {"planning": 0.01, "physics": 0.02},
        "tcp_tip_distance": 0.2,
        "tcp_block_distance": 0.15,
        "tcp_block_angle": 0.4,
        "grew": True,
        "block_count": 2,
    }
    s = parse_step(reply)
    assert s.height_field.shape == (12, 12)
    assert s.height_field[1, 0] == 12.0
    assert (s.tower_height, s.tower_height_before, s.grew, s.block_count) == (0.16, 0.08, True, 2)
    assert not s.collided
    assert s.tcp_pose == (0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0)
    assert s.timings == {"planning": 0.01, "physics": 0.02}
    assert parse_step({**reply, "reachable": False}).collided
    assert parse_step({**reply, "collision": "static"}).collided


def test_tower_blocks() -> None:
    from agent.envs.scene_api import tower_blocks

    assert [tower_blocks(h) for h in (0.0, 0.075, 0.08, 0.12, 0.159, 0.24, 0.4)] == [0, 1, 1, 1, 2, 3, 5]
