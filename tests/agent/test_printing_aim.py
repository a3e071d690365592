"""The block-aimed action of the printing env (``aim="block"``, issue 30): an object-centric action whose first
value chooses an initial block and the next two an offset from the top of the structure on it."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import agent.envs  # noqa: F401  (registration)
from agent.baselines import BlockAimOracle, ConstantPolicy, PrintOracle, oracle_for, play
from agent.cases import CASE_B
from agent.envs.printing import AIM_REACH, aimed_action
from agent.errors import InvalidAction
from simulation.worker.scenes.printing_spec import PrintingConfig

CFG = PrintingConfig(action_mode="pose", pose_height="structure")  # field centre (-0.75, 0), 0.5 m square
BLOCKS = [{"position": [-0.625, 0.0, 0.045]}, {"position": [-0.875, 0.125, 0.045]}]
NO_SEED = {"encoder": "heights16", "action_mode": "pose", "pose_height": "structure", "seed_on_table": False}


def test_the_first_value_chooses_the_block_and_the_next_two_offset_from_its_top() -> None:
    rest = [0.1, 0.2, 0.3, 0.4, 0.5]
    a, k = aimed_action(np.array([-1.0, 0.0, 0.0, *rest]), BLOCKS, (), CFG)
    assert k == 0 and a[:2] == pytest.approx([0.5, 0.0]) and a[2:] == pytest.approx(rest)
    a, k = aimed_action(np.array([0.0, 1.0, -0.5, *rest]), BLOCKS, (), CFG)  # the second half of the range
    assert k == 1 and a[:2] == pytest.approx([-0.5 + AIM_REACH / 0.25, 0.5 - 0.5 * AIM_REACH / 0.25])
    assert aimed_action(np.array([1.0, 0, 0, *rest]), BLOCKS, (), CFG)[1] == 1  # the top end is the last block
    # the top of the structure on the block, as the last reply measured it, once there is one
    a, _ = aimed_action(np.array([-1.0, 0, 0, *rest]), BLOCKS, ((-0.6, 0.05, 0.3), (-0.875, 0.125, 0.09)), CFG)
    assert a[:2] == pytest.approx([0.6, 0.2])
    a, k = aimed_action(np.array([-1.0, 1.0, 1.0, *rest]), [{"position": [-0.52, 0.24, 0.045]}], (), CFG)
    assert k == 0 and a[:2] == pytest.approx([1.0, 1.0])  # clipped to the field
    a, k = aimed_action(np.array([0.3, 1.0, 0.0, *rest]), [], (), CFG)
    assert k == -1 and a[:2] == pytest.approx([AIM_REACH / 0.25, 0.0])  # no block: from the field's centre


def test_the_env_prints_on_the_chosen_block_and_refuses_what_does_not_fit(tmp_path: Path) -> None:
    env = gym.make("deepbuilder/PrintingLocal-v0", config=NO_SEED, observe="encoded+objects", aim="block",
                   reward={"proximity_when": "printable"}, session_dir=str(tmp_path / "s"))
    assert env.action_space.shape == (8,)
    oracle = oracle_for(CASE_B, env)
    assert isinstance(oracle, BlockAimOracle)
    got = play(env, oracle, 100002)
    assert got["final_segments_on_structure"] >= 10 and got["final_segments_on_table"] == 0
    # a constant action keeps choosing the same block, wherever the start put it
    _, info = env.reset(seed=100001)
    blocks = [b["position"][:2] for b in info["blocks"]]
    const = np.array([-1.0, 0, 0, -0.5, 0, 0, 0, 0], dtype=np.float32)
    _, _, _, _, step = env.step(const)
    assert step["aimed_block"] == 0
    x, y = step["scene_action"][:2]
    assert x * 0.25 - 0.75 == pytest.approx(blocks[0][0], abs=1e-6)
    assert y * 0.25 == pytest.approx(blocks[0][1], abs=1e-6)
    with pytest.raises(InvalidAction, match="expected 8 action values"):
        env.step(np.zeros(7, dtype=np.float32))
    env.close()
    with pytest.raises(ValueError, match="structure-relative pose action for aim 'block'"):
        gym.make("deepbuilder/PrintingLocal-v0", config={"encoder": "heights16"}, aim="block")
    with pytest.raises(ValueError, match="expected aim one of"):
        gym.make("deepbuilder/PrintingLocal-v0", config=NO_SEED, aim="tip")


def test_the_block_aimed_oracle_builds_what_the_field_oracle_builds(tmp_path: Path) -> None:
    """The same columns in either action (the same scene and start): the oracle's score is the scene's, not the
    action's; a constant that always chooses the first block prints only on it."""
    kw = {"config": NO_SEED, "observe": "encoded+objects", "reward": {"proximity_when": "printable"}}
    aimed = gym.make("deepbuilder/PrintingLocal-v0", aim="block", session_dir=str(tmp_path / "a"), **kw)
    field = gym.make("deepbuilder/PrintingLocal-v0", session_dir=str(tmp_path / "f"), **kw)
    a = play(aimed, BlockAimOracle(aimed.unwrapped.scene_cfg), 100001)
    f = play(field, PrintOracle(field.unwrapped.scene_cfg), 100001)
    assert a["final_segments_on_structure"] == f["final_segments_on_structure"] > 0
    c = play(aimed, ConstantPolicy(np.array([-1.0, 0, 0, -0.5, 0, 0, 0, 0])), 100001)
    assert 0 < c["final_segments_on_structure"] < a["final_segments_on_structure"]
    aimed.close()
    field.close()


def test_the_last_outcome_shows_in_the_observation(tmp_path: Path) -> None:
    """``observe="encoded+objects+last"``: after an action the observation ends with printed, collided and the
    action's values, so that a failed attempt (the structure as it was) is no longer the state before it."""
    env = gym.make("deepbuilder/PrintingLocal-v0", config=NO_SEED, observe="encoded+objects+last", aim="block",
                   reward={"proximity_when": "printable"}, obs_noise_std=0.0, session_dir=str(tmp_path / "s"))
    plain = gym.make("deepbuilder/PrintingLocal-v0", config=NO_SEED, observe="encoded+objects", aim="block",
                     obs_noise_std=0.0, session_dir=str(tmp_path / "p"))
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 2 + 8
    obs, _ = env.reset(seed=100001)
    assert np.all(obs[-10:] == 0.0)
    miss = np.array([-1.0, 1.0, 1.0, -1.0, 0, 0, 0, 0], dtype=np.float32)  # 9 cm off the block: no support there
    after, _, _, _, info = env.step(miss)
    assert not info["printable"]
    assert after[-10] == 0.0 and after[-9] == float(info["collision"] not in ("none", None))
    assert after[-8:] == pytest.approx(miss)
    assert not np.array_equal(after, obs)  # the scene's state is unchanged, the observation is not
    hit = np.array([-1.0, 0, 0, -0.5, 0, 0, 0, 0], dtype=np.float32)
    printed, _, _, _, info = env.step(hit)
    assert info["printable"] and printed[-10] == 1.0 and printed[-9] == 0.0
    env.close()
    plain.close()
