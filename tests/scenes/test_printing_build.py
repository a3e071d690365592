"""The printing scene's measures of what was built (issue 30), its placed blocks, and the env's objects: a
column on a block stands on the structure, a column on the table does not, and the objects say where to aim."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from pydantic import ValidationError

import agent.envs  # noqa: F401  (registers the ids)
from agent.envs.printing import BLOCK_VALUES, objects_vector
from simulation.sim.printing_cell import action_into
from simulation.worker.scenes.printing import ActArgs, PrintingConfig, PrintingScene, ResetArgs

STRUCTURE = {"action_mode": "pose", "pose_height": "structure", "encoder": "heights16"}


def test_placed_blocks_stand_where_the_config_says(tmp_path: Path) -> None:
    cfg = PrintingConfig(**STRUCTURE, block_positions=[(-0.85, 0.1, 30.0), (-0.65, -0.1, 0.0)])
    scene = PrintingScene(cfg, tmp_path)
    for seed in (1, 2):  # the seed no longer moves them
        blocks = scene.reset(ResetArgs(seed=seed))["blocks"]
        assert [b["position"][:2] for b in blocks] == [pytest.approx([-0.85, 0.1]), pytest.approx([-0.65, -0.1])]
        assert blocks[0]["yaw"] == pytest.approx(np.radians(30.0))
    scene.close()


@pytest.mark.parametrize(("positions", "match"), [
    ([(-0.3, 0.0, 0.0)], "within the play field"),
    ([(-0.75, 0.0, 0.0), (-0.75, 0.05, 0.0)], "at least 0.127 m apart"),
])
def test_placed_blocks_are_checked(positions: list[tuple[float, float, float]], match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        PrintingConfig(**STRUCTURE, block_positions=positions)


def test_a_column_on_the_block_is_on_the_structure_one_beside_it_is_not(tmp_path: Path) -> None:
    cfg = PrintingConfig(**STRUCTURE, block_positions=[(-0.8, 0.05, 0.0)])
    scene = PrintingScene(cfg, tmp_path)
    start = scene.reset(ResetArgs(seed=0))
    assert (start["tallest_height"], start["segments_on_structure"]) == (pytest.approx(0.09), 0)
    on = scene.act(ActArgs(action=action_into(cfg, -0.8, 0.05, 0.01)))
    assert on["printable"] and on["segments_on_structure"] == 1 and on["tallest_on_block"]
    assert on["block_tops"][0][2] == pytest.approx(on["tallest_height"]) and on["tallest_height"] > 0.16
    off = scene.act(ActArgs(action=action_into(cfg, -0.8, -0.15, 0.01)))  # on the table, 20 cm away
    assert off["printable"] and (off["segments_on_structure"], off["segments_on_table"]) == (1, 1)
    assert off["tallest_segments"] == 1 and off["outside_share"] == 0.0 and off["segment_outside_share"] == 0.0
    x_edge = cfg.field_center[0] + cfg.field_size[0] / 2  # a segment centred on the field's edge: half outside
    edge = scene.act(ActArgs(action=action_into(cfg, x_edge, -0.15, 0.01)))
    assert edge["printable"] and edge["segment_outside_share"] == pytest.approx(0.5, abs=0.05)
    missed = scene.act(ActArgs(action=[1.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0]))
    assert not missed["printable"] and missed["segment_outside_share"] == 0.0  # nothing printed, nothing outside
    scene.close()


def test_the_objects_say_where_the_blocks_and_the_tops_are() -> None:
    cfg = PrintingConfig(**STRUCTURE)
    blocks = [{"position": [-0.75 + 0.125, -0.125, 0.045]}]
    v = objects_vector(blocks, ((-0.75 + 0.125, -0.125, 0.25),), (-0.75, 0.25, 0.5), cfg, slots=3)
    assert v.shape == (3 * BLOCK_VALUES + 3,)
    assert v[:BLOCK_VALUES] == pytest.approx([1.0, 0.5, -0.5, 0.5, -0.5, 0.5])
    assert not v[BLOCK_VALUES:3 * BLOCK_VALUES].any()  # empty slots
    assert v[-3:] == pytest.approx([0.0, 1.0, 1.0])


def test_the_env_observes_the_objects_and_reports_the_build() -> None:
    env = gym.make("deepbuilder/PrintingLocal-v0", config={**STRUCTURE, "block_positions": [(-0.8, 0.05, 0.0)]},
                   observe="encoded+objects", obs_noise_std=0.0, max_actions=2)
    obs, info = env.reset(seed=0)
    assert obs.shape == (16 * 16 + 3 * BLOCK_VALUES + 3,)  # the slots of up to 3 drawn blocks: one placed
    assert obs[256:262] == pytest.approx([1.0, -0.2, 0.2, -0.2, 0.2, 0.18], abs=1e-5)
    cfg = env.unwrapped.scene_cfg  # type: ignore[attr-defined]
    for _ in range(2):
        obs, _, _, truncated, info = env.step(np.asarray(action_into(cfg, -0.8, 0.05, 0.01), dtype=np.float32))
    assert truncated and obs[261] > 0.18 + 2 * 0.15  # the block's top rose by two segments (in volume heights)
    play = info["play"]
    assert (play["final_segments_on_structure"], play["final_tallest_segments"]) == (2, 2)
    with pytest.raises(ValueError, match="expected observe one of"):
        gym.make("deepbuilder/PrintingLocal-v0", observe="objects")
    env.close()
