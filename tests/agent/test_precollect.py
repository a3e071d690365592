"""Pre-collected random plays land in the learner's replay buffer: every transition, in order, unchanged --
through ``fill_replay_buffer`` for 1 and 2 sessions, and through a real ``train`` run's saved buffer."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from agent.precollect import Transitions, collect_random, fill_replay_buffer, play_ends
from agent.train import TrainConfig, build_model, train
from agent.vec import make_vec_env

ENV = "deepbuilder/BlockStackingLocal-v0"


@pytest.fixture(scope="module")
def collected(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Transitions]:
    venv = make_vec_env(ENV, 1, {}, session="pre", seed=3)
    try:
        data, figures = collect_random(venv, 3, seed=3, progress=False)
    finally:
        venv.close()
    assert figures["plays"] == 3 and len(data) == 60
    path = data.save(tmp_path_factory.mktemp("pre") / "random.npz", meta=figures)
    return path, Transitions.load(path)


def test_saved_transitions_load_unchanged(collected: tuple[Path, Transitions]) -> None:
    path, data = collected
    again = Transitions.load(path)
    for key in ("obs", "next_obs", "actions", "rewards", "terminated"):
        np.testing.assert_array_equal(getattr(again, key), getattr(data, key))
    assert data.obs.shape == (60, 144) and data.actions.shape == (60, 6)
    assert np.all(np.abs(data.actions) <= 1.0) and len(np.unique(data.actions[:, 0])) == 60  # random actions
    assert np.any(data.rewards != data.rewards[0])  # not one constant penalty


@pytest.mark.parametrize("n_envs", [1, 2])
def test_fill_lands_every_transition_in_order(collected: tuple[Path, Transitions], n_envs: int) -> None:
    _, data = collected
    venv = make_vec_env(ENV, n_envs, {}, session=f"fill{n_envs}", seed=0, subprocess=False)
    try:
        model = build_model(TrainConfig(n_envs=n_envs, plays=1), venv, pre_transitions=len(data))
        rb = model.replay_buffer
        assert rb is not None
        added = fill_replay_buffer(rb, data)
    finally:
        venv.close()
    assert added == len(data) == rb.size() * n_envs
    rows = len(data) // n_envs
    np.testing.assert_array_equal(rb.observations[:rows].reshape(-1, 144), data.obs)
    np.testing.assert_array_equal(rb.next_observations[:rows].reshape(-1, 144), data.next_obs)
    np.testing.assert_array_equal(rb.actions[:rows].reshape(-1, 6), data.actions)
    np.testing.assert_array_equal(rb.rewards[:rows].reshape(-1), data.rewards)
    # a one-step target's done (SB3: done and not a time limit) is the termination, as collected
    one_step = rb.dones[:rows] * (1.0 - rb.timeouts[:rows])
    np.testing.assert_array_equal(one_step.reshape(-1), data.terminated.astype(np.float32))
    # every play's end is marked where an n-step target stops: 60 drops of one session are 3 plays of 20; read as
    # two sessions' rows no row follows on from the last, so every one is an end (n-step falls back to one step)
    ends = (rb.dones[:rows] > 0).reshape(-1)
    np.testing.assert_array_equal(ends, play_ends(data, n_envs))
    assert list(np.flatnonzero(ends)) == ([19, 39, 59] if n_envs == 1 else list(range(60)))
    assert not rb.observations[rows:].any()  # nothing else was added


def test_a_training_run_keeps_the_precollected_transitions(collected: tuple[Path, Transitions],
                                                           tmp_path: Path) -> None:
    path, data = collected
    cfg = TrainConfig(run_dir=str(tmp_path / "run"), plays=1, buffer=str(path), progress_bar=False,
                      checkpoint_every=0)
    train(cfg)
    with (tmp_path / "run" / "checkpoint" / "replay_buffer.pkl").open("rb") as fh:
        rb = pickle.load(fh)
    assert rb.size() == len(data) + 20  # the pre-collected plays, then the one trained play
    np.testing.assert_array_equal(rb.observations[: len(data), 0], data.obs)
    np.testing.assert_array_equal(rb.rewards[: len(data), 0], data.rewards)
    assert not np.array_equal(rb.actions[len(data):len(data) + 20, 0], data.actions[:20])
