"""The references a learner is measured against (``agent.baselines``), on the real scenes: the oracle reads the
blocks and builds on them wherever they stand, a fixed aim does not, and the search keeps the best it saw."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import agent.envs  # noqa: F401  (registers the ids)
from agent.baselines import (
    ORACLE_YAWS_ONLY,
    RETRY_STEPS,
    AsModel,
    ConstantPolicy,
    ModelPolicy,
    PrintOracle,
    RandomPolicy,
    StackOracle,
    StepOnFail,
    best_constant,
    block_sweep,
    oracle_for,
    play,
    rows_of,
    sweep_positions,
)
from agent.cases import CASE_A, CASE_B
from agent.evaluate import evaluate

B = "deepbuilder/PrintingLocal-v0"
NO_SEED = {"action_mode": "pose", "pose_height": "structure", "encoder": "heights16", "seed_on_table": False,
           "material": "rigid"}


@pytest.fixture(scope="module")
def env_b() -> Any:
    env = gym.make(B, config=NO_SEED, obs_noise_std=0.0, max_actions=12)
    yield env
    env.close()


def test_the_oracle_builds_on_the_blocks_where_a_constant_and_random_do_not(env_b: Any) -> None:
    cfg = env_b.unwrapped.scene_cfg
    seeds = [100000, 100001]
    oracle = rows_of(env_b, PrintOracle(cfg), seeds, CASE_B)
    constant = rows_of(env_b, ConstantPolicy(np.zeros(7)), seeds, CASE_B)
    rnd = rows_of(env_b, RandomPolicy(7, seed=0), seeds, CASE_B)
    on = {name: np.mean([r["segments_on_blocks"] for r in rows])
          for name, rows in (("oracle", oracle), ("constant", constant), ("random", rnd))}
    assert on["oracle"] >= 6 and on["oracle"] > 2 * max(on["constant"], on["random"]), on
    assert all(r["segments_on_table"] == 0 for r in oracle)  # without seeding nothing stands apart
    assert min(r["tallest_height_m"] for r in oracle) > 0.4


def test_the_oracle_through_evaluate_reads_the_reset_and_every_step(env_b: Any) -> None:
    cfg = env_b.unwrapped.scene_cfg
    direct = rows_of(env_b, PrintOracle(cfg), [100000], CASE_B)[0]
    result = evaluate(AsModel(PrintOracle(cfg)), B, {"config": NO_SEED, "obs_noise_std": 0.0, "max_actions": 12},
                      episodes=1, seed=100000)
    assert result["episodes"][0]["segments_on_blocks"] == direct["segments_on_blocks"] > 0


def test_the_sweep_tells_a_fixed_aim_from_a_state_reading_policy() -> None:
    cfg = gym.make(B, config=NO_SEED).unwrapped.scene_cfg  # type: ignore[attr-defined]

    def make(positions: list[tuple[float, float, float]]) -> Any:
        return gym.make(B, config={**NO_SEED, "block_positions": positions}, obs_noise_std=0.0, max_actions=6)

    positions = sweep_positions(cfg, 2)
    assert len(positions) == 4 and all(abs(x - cfg.field_center[0]) < cfg.field_size[0] / 2 for x, _ in positions)
    rows = block_sweep(make, [PrintOracle(cfg), ConstantPolicy(np.zeros(7))], positions, CASE_B, seed=0)
    built = {name: sum(r["segments_on_blocks"] >= 3 for r in rs) for name, rs in rows.items()}
    assert built == {"oracle": 4, "constant": 0}


@pytest.mark.parametrize("x", [-0.936, -0.657])
def test_the_oracle_leans_where_a_straight_column_stops(x: float) -> None:
    """At the sweep's far row the straight column ends unreachable after 7 segments, near the robot the forearm hits
    the print head after 7: leaning or stepping toward the base, the oracle prints on."""
    env = gym.make(B, config={**NO_SEED, "block_positions": [(x, 0.0, 0.0)]}, obs_noise_std=0.0, max_actions=12)
    try:
        cfg = env.unwrapped.scene_cfg  # type: ignore[attr-defined]
        straight = play(env, PrintOracle(cfg, ORACLE_YAWS_ONLY), 0)["final_segments_on_structure"]
        leaning = play(env, PrintOracle(cfg), 0)["final_segments_on_structure"]
    finally:
        env.close()
    assert straight < 8 <= leaning, (straight, leaning)


def test_the_search_keeps_the_best_constant_it_saw(env_b: Any) -> None:
    found = best_constant(env_b, CASE_B, [0], "segments_on_blocks", size=7, iterations=2, population=3, seed=1)
    bests = [b for _, b in found.history]
    assert bests == sorted(bests) and found.score == bests[-1]
    again = rows_of(env_b, ConstantPolicy(found.action), [0], CASE_B)[0]["segments_on_blocks"]
    assert again == found.score  # the scene is deterministic per seed: its score is reproduced


def test_an_oracle_only_where_it_can_read_the_state() -> None:
    joints = gym.make(B, config={"encoder": "heights16"})
    assert oracle_for(CASE_B, joints) is None
    heights = gym.make("deepbuilder/BlockStackingLocal-v0", config={"action_mode": "pose",
                                                                      "pose_height": "structure"})
    assert oracle_for(CASE_A, heights) is None
    tip = gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip",
                   config={"action_mode": "pose", "pose_height": "structure"})
    assert isinstance(oracle_for(CASE_A, tip), StackOracle)
    with pytest.raises(ValueError, match="structure-relative pose action"):
        PrintOracle(joints.unwrapped.scene_cfg)  # type: ignore[attr-defined]
    for env in (joints, heights, tip):
        env.close()


def test_the_stack_oracle_builds_on_a_stack_that_stands() -> None:
    """Case A's variant with stacks already standing (``initial_stacks``): the oracle drops on the tallest one."""
    env = gym.make("deepbuilder/BlockStackingLocal-v0", observe="heights+tip", obs_noise_std=0.0, max_drops=4,
                   config={"action_mode": "pose", "pose_height": "structure", "initial_stacks": [2, 2],
                           "initial_stack_blocks": [3, 3]})
    try:
        row = rows_of(env, StackOracle(), [3], CASE_A)[0]
        assert row["final_stack_blocks"] == 3 + 4  # every drop on the standing 3-block stack
    finally:
        env.close()


class _Recorder:
    """A model's ``predict`` interface that records whether the mean was asked (the wrapper's logic only)."""

    def __init__(self) -> None:
        self.asked: list[bool] = []

    def predict(self, obs: np.ndarray, deterministic: bool = True) -> tuple[np.ndarray, None]:
        self.asked.append(deterministic)
        return np.zeros(3, dtype=np.float32), None


@pytest.mark.parametrize("resample", [False, True])
def test_a_model_policy_samples_after_a_print_that_printed_nothing_only_when_asked(resample: bool) -> None:
    model = _Recorder()
    policy = ModelPolicy(model, resample_on_fail=resample)
    policy.reset(np.zeros(3), {})
    outcomes = [{"printable": True}, {"printable": False}, {"printable": True, "toolpath_failed": True},
                {"printable": True}]
    for info in outcomes:
        policy.act(np.zeros(3))
        policy.after(info)
    policy.act(np.zeros(3))
    assert model.asked == ([True, True, False, False, True] if resample else [True] * 5)
    policy.after({"printable": False})
    policy.reset(np.zeros(3), {})  # a new play starts from the mean
    policy.act(np.zeros(3))
    assert model.asked[-1] is True


class _Record(ConstantPolicy):
    """A constant that records what it was told after each step (StepOnFail forwards ``after``)."""

    def __init__(self, action: list[float]) -> None:
        super().__init__(action)
        self.told: list[dict[str, Any]] = []

    def after(self, info: dict[str, Any]) -> None:
        self.told.append(info)


def test_a_stepped_retry_moves_the_print_a_step_further_per_failure_and_back_after_a_print() -> None:
    inner = _Record([0.95, 0.0, 0.3])
    policy = StepOnFail(inner)
    policy.reset(np.zeros(3), {})
    obs, failed, ok = np.zeros(3), {"printable": True, "toolpath_failed": True}, {"printable": True}
    assert np.allclose(policy.act(obs), [0.95, 0.0, 0.3])
    policy.after(failed)
    assert np.allclose(policy.act(obs), [1.0, 0.0, 0.3])  # the first step (+x), clipped to the box
    policy.after({"printable": False})
    assert np.allclose(policy.act(obs), [0.95, RETRY_STEPS[1][1], 0.3])  # the second: +y, the rest kept
    policy.after(ok)
    assert np.allclose(policy.act(obs), [0.95, 0.0, 0.3]) and inner.told == [failed, {"printable": False}, ok]
    for _ in range(len(RETRY_STEPS) + 1):  # the steps cycle
        policy.after(failed)
    assert np.allclose(policy.act(obs)[:2], np.clip(np.array([0.95, 0.0]) + RETRY_STEPS[0], -1, 1))
    policy.reset(obs, {})
    assert np.allclose(policy.act(obs), [0.95, 0.0, 0.3])
    with pytest.raises(ValueError, match="at least one x, y step"):
        StepOnFail(inner, steps=())


def test_a_stepped_retry_builds_a_column_where_the_same_aim_is_refused_to_the_end_of_the_play() -> None:
    from agent import briefs
    from agent.goal_anchor import AnchoredConstantPolicy
    from agent.goal_baselines import play_brief

    env: Any = gym.make("deepbuilder/PrintingGoalLocal-v0", briefs=briefs.select("held_out:column"),
                        config={"material": "ninjaflex"}).unwrapped
    try:
        def aim() -> AnchoredConstantPolicy:  # a print at the centroid of what the goal lacks
            return AnchoredConstantPolicy(np.zeros(env.action_space.shape), env.goal_cells())

        plain, stepped = (play_brief(env, p, 100008, None) for p in (aim(), StepOnFail(aim())))
    finally:
        env.close()
    assert plain["segments"] == 0 and not plain["success"], plain  # a refused tool path, the same every action
    assert stepped["segments"] >= 3 and stepped["success"], stepped
