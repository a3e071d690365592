"""Each term of the paper's reward shaping, with the text's direction (nearer earns more); and the reward of the
real scene under actions that try to game it (stuck blocks, the block source, off-field drops, the corners of the
action space)."""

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
    reward_params,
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
    # a stuck block rests at the TCP by construction: no control reward for it, and no growth
    stuck = shaped_reward(info(stuck=True, grew=True, tcp_block_distance=0.0, tcp_block_angle=0.0))
    assert stuck.control == 0.0 and stuck.growth == 0.0 and stuck.total == pytest.approx(-0.05)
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
    assert (s.stack_blocks, s.stack_blocks_before, s.height_grew) == (0, 0, False)
    s2 = parse_step({**reply, "stack_blocks_after": 2, "stack_blocks_before": 1, "height_grew": True})
    assert (s2.stack_blocks, s2.stack_blocks_before, s2.height_grew) == (2, 1, True)
    assert parse_step({**reply, "reachable": False}).collided
    assert parse_step({**reply, "collision": "static"}).collided


def test_tower_blocks() -> None:
    from agent.envs.scene_api import tower_blocks

    assert [tower_blocks(h) for h in (0.0, 0.075, 0.08, 0.12, 0.159, 0.24, 0.4)] == [0, 1, 1, 1, 2, 3, 5]


def test_growth_measure_stack_or_height() -> None:
    stack_only = info(grew=True, height_grew=False)
    height_only = info(grew=False, height_grew=True)
    assert shaped_reward(stack_only).growth == pytest.approx(0.7) and shaped_reward(height_only).growth == 0.0
    by_height = RewardParams(growth_measure="height")
    assert shaped_reward(stack_only, by_height).growth == 0.0
    assert shaped_reward(height_only, by_height).growth == pytest.approx(0.7)
    with pytest.raises(ValueError, match="growth_measure"):
        shaped_reward(stack_only, RewardParams(growth_measure="volume"))  # type: ignore[arg-type]


def test_stack_preset_pays_more_for_a_higher_level_and_nothing_without_growth() -> None:
    stack = reward_params("stack")
    assert reward_params("paper") == PAPER and stack.growth_per_level > 0
    first = shaped_reward(info(grew=True, stack_blocks=1), stack).growth
    fifth = shaped_reward(info(grew=True, stack_blocks=5), stack).growth
    assert first == pytest.approx(PAPER.growth) and fifth == pytest.approx(PAPER.growth + 4 * stack.growth_per_level)
    # a tall stack that did not grow, a stuck block and a collision pay no growth
    assert shaped_reward(info(grew=False, stack_blocks=5), stack).growth == 0.0
    assert shaped_reward(info(grew=True, stuck=True, stack_blocks=5), stack).growth == 0.0
    assert shaped_reward(info(grew=True, stack_blocks=5, collision="self"), stack).total == PAPER.collision
    # the paper's preset ignores the level
    assert shaped_reward(info(grew=True, stack_blocks=5)).growth == pytest.approx(PAPER.growth)


def build_knock_rebuild(p: RewardParams) -> float:
    """The growth a play earns that builds 4 levels, loses 3 of them (a collapse to 1), builds them again: the
    sequence SAC learnt under the paper's reward (10.7 growths a play for a 4.5-block stack)."""
    steps = [info(grew=True, stack_blocks=n, stack_blocks_before=n - 1) for n in (1, 2, 3, 4)]
    steps.append(info(collapsed=True, stack_blocks=1, stack_blocks_before=4))
    steps += [info(grew=True, stack_blocks=n, stack_blocks_before=n - 1) for n in (2, 3, 4)]
    return sum(shaped_reward(s, p).growth for s in steps)


def test_collapse_refund_pays_each_level_once_however_often_it_is_built() -> None:
    """Adversarial: knocking a stack down and building it again pays the paper's growth twice; with the refund (the
    ``net`` preset) the play earns what holding the stack earns, and the refund of a level is what it paid (the
    stack preset's rising levels included); a collapse without the refund costs only the paper's -0.05."""
    net = reward_params("net")
    assert net.collapse_refund and {**net.__dict__, "collapse_refund": False} == PAPER.__dict__
    assert build_knock_rebuild(PAPER) == pytest.approx(7 * PAPER.growth)
    assert build_knock_rebuild(net) == pytest.approx(4 * PAPER.growth)
    stack_net = reward_params("tall")
    assert stack_net == RewardParams(growth_per_level=0.35, collapse_refund=True)
    assert build_knock_rebuild(stack_net) == pytest.approx(sum(0.7 + 0.35 * k for k in range(4)))
    drop = info(collapsed=True, stack_blocks=1, stack_blocks_before=4)
    assert shaped_reward(drop).total == pytest.approx(PAPER.collapse)
    assert shaped_reward(drop, net).growth == pytest.approx(-3 * PAPER.growth)
    assert shaped_reward(drop, net).collapse == pytest.approx(PAPER.collapse)
    # no level lost (a block on another stack, a source drop): nothing given back
    assert shaped_reward(info(stack_blocks=4, stack_blocks_before=4), net).growth == 0.0
    assert shaped_reward(info(collision="table", stack_blocks=0, stack_blocks_before=4), net).total == PAPER.collision


def test_reward_params_from_a_mapping_and_bad_specs() -> None:
    p = reward_params({"preset": "stack", "collision": -0.5})
    assert p.collision == -0.5 and p.growth_per_level == reward_params("stack").growth_per_level
    with pytest.raises(ValueError, match="preset"):
        reward_params("tallest")
    with pytest.raises(ValueError, match="growth_per_levle"):
        reward_params({"growth_per_levle": 1.0})


def test_the_env_takes_the_reward_by_name(tmp_path) -> None:
    import gymnasium as gym

    import agent.envs  # noqa: F401

    env = gym.make("deepbuilder/BlockStackingLocal-v0", reward="stack", session_dir=str(tmp_path))
    try:
        step = info(grew=True, stack_blocks=3)
        assert env.unwrapped.reward_fn(step).growth == pytest.approx(0.7 + 2 * 0.35)
    finally:
        env.close()


# ------------------------------------------------------------------ the real scene, adversarial actions
@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory):
    from simulation.worker.scenes.block_stacking import BlockStackingConfig, BlockStackingScene

    s = BlockStackingScene(BlockStackingConfig(), tmp_path_factory.mktemp("scene"))
    yield s
    s.close()


def _step(scene, action: list[float]):
    from simulation.worker.scenes.block_stacking import ActArgs

    step = parse_step(scene.act(ActArgs(action=list(action))))
    return step, shaped_reward(step)


def _reset(scene, seed: int = 0) -> None:
    from simulation.worker.scenes.block_stacking import ResetArgs

    scene.reset(ResetArgs(seed=seed))


def test_real_stuck_block_earns_no_control_reward(scene) -> None:
    from simulation.worker.scenes.block_stacking import ACTION_SPAN
    from tests.support.poses import action_at, joints_at

    _reset(scene)
    q = joints_at(-0.8, 0.0, 0.6, np.eye(3))  # TCP z up: the released block lies in the open gripper
    step, terms = _step(scene, (q / ACTION_SPAN).tolist())
    assert step.stuck and not step.collided
    assert step.tcp_block_distance < 0.12  # it rests at the TCP: the control terms would pay in full
    assert terms.control == 0.0 and terms.growth == 0.0
    assert terms.total == pytest.approx(terms.proximity - 0.05)
    _reset(scene)
    _, clean_high = _step(scene, action_at(-0.8, 0.0, 0.6))  # a clean drop from 56 cm over the field
    assert terms.total < clean_high.total


def test_real_block_turned_a_quarter_earns_the_full_angle_term(scene, monkeypatch) -> None:
    import math

    import pybullet as p

    from simulation.sim import world
    from tests.support.poses import action_at

    create = world.create_block

    def turned(client, spec, position, quaternion=(0.0, 0.0, 0.0, 1.0)):
        q = p.multiplyTransforms((0, 0, 0), quaternion, (0, 0, 0), p.getQuaternionFromEuler((0, 0, math.pi / 2)))[1]
        return create(client, spec, position, q)

    _reset(scene)
    monkeypatch.setattr(world, "create_block", turned)
    step, terms = _step(scene, action_at(-0.7, 0.0, 0.06))
    assert step.tcp_block_angle < 0.03  # the same block: no angle between it and the TCP
    assert terms.control == pytest.approx(0.15)  # 2 cm below the TCP, no angle: both terms in full


def test_real_source_and_off_field_drops_never_pay_growth(scene) -> None:
    from tests.support.poses import SOURCE_ACTION, action_at

    dropped = 0
    # two blocks on the source (a third would block the home pose), then, afresh, four off the field
    for k, action in enumerate((SOURCE_ACTION, SOURCE_ACTION, action_at(-0.7, 0.72, 0.06),
                                action_at(-0.7, 0.72, 0.14), action_at(-1.22, 0.2, 0.06),
                                action_at(-0.5, -0.6, 0.06))):
        if k in (0, 2):
            _reset(scene)
        step, terms = _step(scene, action)
        dropped += not step.collided and not step.stuck
        assert terms.growth == 0.0 and step.stack_blocks == 0 and step.tower_height == 0.0
        assert terms.total < 0.31  # proximity + control at most: never a growth reward
    assert dropped == 6


def test_corners_and_faces_of_the_action_space_earn_growth_only_for_a_stack_on_the_field(scene) -> None:
    from simulation.worker.scenes.block_stacking import NoArgs

    _reset(scene)
    for corner in itertools.product((-1.0, 1.0), repeat=6):  # every corner collides (measured): the penalty only
        step, terms = _step(scene, list(corner))
        assert step.collided and terms.total == pytest.approx(-0.25)
    rng = np.random.default_rng(11)
    faces = np.where(rng.random((300, 6)) < 0.5, rng.choice([-1.0, 1.0], (300, 6)), rng.uniform(-1, 1, (300, 6)))
    grew = dropped = 0
    for k, action in enumerate(faces):
        if k % 20 == 0:
            _reset(scene, k)
        before = scene.state(NoArgs())
        step, terms = _step(scene, action.tolist())
        after = scene.state(NoArgs())
        dropped += not step.collided
        if terms.growth > 0:
            grew += 1
            assert after["stack_blocks"] == before["stack_blocks"] + 1
            assert after["stack_levels"][-1] >= 1  # the new block is in a stack on the field
            x, y = after["blocks"][-1][:2]
            assert abs(x + 0.7) <= 0.48 and abs(y) <= 0.48  # over the play field
        else:
            assert after["stack_blocks"] <= before["stack_blocks"]
        assert -0.25 <= terms.total <= 1.0
    print(f"faces: {dropped} of 300 dropped, {grew} grew")
    assert dropped >= 5  # enough real drops that the checks above meant something
