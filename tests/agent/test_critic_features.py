"""SAC's critic given the action relative to the state (``--critic-relative``, :mod:`agent.critic_features`): on a
one-step aiming task whose target point sits among distractors in the observation, real sbx training with the
relative critic aims where the plain critic does not learn to within the same budget, its Q falls off the target,
and the critic survives save and load. The option's parsing and checks, and the CLI's one-line errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import jax
import numpy as np
import pytest
from gymnasium import spaces

from agent import learners
from agent.cli import main
from agent.envs import block_stacking, printing, scene_api
from agent.relative import critic_pairs, groups


class AimEnv(gym.Env):
    """One step a play: 20 distractor values and a target x, y; the reward is 1 - 5 * the aim's distance, >= 0."""

    observation_space = spaces.Box(-1.0, 1.0, (22,), np.float32)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._o = self.np_random.uniform(-0.8, 0.8, 22).astype(np.float32)
        return self._o.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        d = float(np.linalg.norm(np.asarray(action) - self._o[20:]))
        return self._o.copy(), max(0.0, 1.0 - 5.0 * d), True, False, {}


def _trained(relative: bool) -> Any:
    from agent.critic_features import policy_kwargs

    kwargs: dict[str, Any] = {"net_arch": [64, 64], **(policy_kwargs([[20, 0], [21, 1]]) if relative else {})}
    model = learners.algo_class("sbx", "sac")("MlpPolicy", AimEnv(), learning_starts=200, seed=0, verbose=0,
                                              ent_coef=0.01, batch_size=64, learning_rate=1e-3, policy_kwargs=kwargs)
    model.learn(3000)
    return model


def _aim_error(model: Any) -> float:
    env, errors = AimEnv(), []
    for s in range(50):
        obs, _ = env.reset(seed=1000 + s)
        errors.append(float(np.linalg.norm(model.predict(obs, deterministic=True)[0] - obs[20:])))
    return float(np.median(errors))


def _q(model: Any, obs: np.ndarray, action: np.ndarray) -> float:
    q = model.policy.qf.apply(model.policy.qf_state.params, obs, action, rngs={"dropout": jax.random.PRNGKey(0)})
    return float(np.asarray(q).min(axis=0).mean())


def test_the_relative_critic_learns_to_aim_where_the_plain_one_does_not(tmp_path: Path) -> None:
    plain, relative = _trained(False), _trained(True)
    assert _aim_error(relative) < 0.1, _aim_error(relative)  # within 0.1: reward >= 0.5
    assert _aim_error(plain) > 2 * _aim_error(relative), (_aim_error(plain), _aim_error(relative))
    obs = np.stack([AimEnv().reset(seed=2000 + s)[0] for s in range(50)])
    on, off = _q(relative, obs, obs[:, 20:]), _q(relative, obs, obs[:, 20:] + np.array([0.3, 0.0], np.float32))
    assert on > 0.6 and off < on - 0.5, (on, off)  # the true values: 1.0 and 0.0
    relative.save(tmp_path / "m.zip")
    again = learners.algo_class("sbx", "sac").load(tmp_path / "m.zip")
    assert type(again.policy.qf).__name__ == "RelativeVectorCritic"
    assert np.allclose(again.predict(obs, deterministic=True)[0], relative.predict(obs, deterministic=True)[0])


def test_the_named_pairs_point_at_the_observations_objects() -> None:
    n = scene_api.GRID[0] * scene_api.GRID[1]
    case_a = "deepbuilder/BlockStackingLocal-v0"
    assert critic_pairs("tip", case_a, {"observe": "heights+tip"}) == [[n, 0], [n + 1, 1]]
    obs = block_stacking.BlockStackingEnv.__new__(block_stacking.BlockStackingEnv)  # its observation, no scene
    obs.observe, obs.height_scale_m, obs.obs_noise_std, obs.max_drops = "heights+tip", 1.0, 0.0, 6
    obs._field_center, obs._field_half = np.array([0.6, 0.1]), np.array([0.25, 0.25])
    values = obs._observe(np.zeros(scene_api.GRID), (0.7, 0.05, 0.3), 2)
    assert values[n] == pytest.approx(0.4) and values[n + 1] == pytest.approx(-0.2)  # (0.7 - 0.6) / 0.25 ...
    case_b, cfg = "deepbuilder/PrintingLocal-v0", {"action_mode": "pose", "encoder": "heights16"}
    slots = printing.PrintingConfig(action_mode="pose", encoder="heights16").initial_blocks[1]
    pairs = critic_pairs("objects", case_b, {"observe": "encoded+objects+last", "config": cfg})
    tops = [256 + k * printing.BLOCK_VALUES + 3 for k in range(slots)] + [256 + slots * printing.BLOCK_VALUES]
    assert pairs == [p for t in tops for p in ([t, 0], [t + 1, 1])]
    assert groups(pairs) == [[2 * k, 2 * k + 1] for k in range(slots + 1)]  # one norm per object
    assert critic_pairs("3:0, 4:1", case_a, {}) == [[3, 0], [4, 1]]
    with pytest.raises(ValueError, match="--observe heights\\+tip"):
        critic_pairs("tip", case_a, {"observe": "heights"})
    with pytest.raises(ValueError, match="encoded\\+objects"):
        critic_pairs("objects", case_b, {"observe": "encoded", "config": cfg})
    with pytest.raises(ValueError, match="OBS:ACT"):
        critic_pairs("3-0", case_a, {})
    with pytest.raises(ValueError, match="backend sbx and algo sac"):
        learners.check_critic_pairs("sb3", "sac", [[0, 0]])
    with pytest.raises(ValueError, match="indices in \\[0, 148\\)"):
        learners.check_critic_pairs("sbx", "sac", [[148, 0]], 148, 6)
    learners.check_critic_pairs("sbx", "td3", [])  # none asked: any learner


@pytest.mark.parametrize("argv, expected", [
    (["--critic-relative", "tip", "--backend", "sbx"], "expected case a with --observe heights+tip"),
    (["--critic-relative", "tip", "--observe", "heights+tip"], "expected backend sbx and algo sac"),
    (["--critic-relative", "x", "--backend", "sbx"], "OBS:ACT pairs"),
])
def test_the_cli_refuses_a_bad_relative_critic_in_one_line(argv: list[str], expected: str, tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--local", "--plays", "1", "--run-dir", str(tmp_path / "r"), "--no-progress", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert expected in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "r").exists()


def test_the_objects_pairs_read_the_blocks_of_a_real_printing_scene() -> None:
    """In-process printing scene, 1-3 drawn blocks: the observation values the pairs name are the blocks' x, y in
    field units (the top of what stands on each: the block itself at the reset)."""
    cfg = {"action_mode": "pose", "encoder": "heights16", "seed_on_table": False}
    kwargs: dict[str, Any] = {"observe": "encoded+objects+last", "config": cfg}
    env = gym.make("deepbuilder/PrintingLocal-v0", **kwargs)
    try:
        obs, _ = env.reset(seed=3)
        scene: Any = env.unwrapped
        pairs = critic_pairs("objects", "deepbuilder/PrintingLocal-v0", kwargs)
        (fx, fy), (sx, sy) = scene.scene_cfg.field_center, scene.scene_cfg.field_size
        assert scene._blocks
        for k, block in enumerate(scene._blocks):
            x, y = block["position"][:2]
            assert obs[pairs[2 * k][0]] == pytest.approx((x - fx) / (sx / 2), abs=0.05)
            assert obs[pairs[2 * k + 1][0]] == pytest.approx((y - fy) / (sy / 2), abs=0.05)
    finally:
        env.close()


def test_a_layer_normalised_critic_trains_on_case_a_keeps_it_on_resume_and_needs_sbx_sac(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from flax.traverse_util import flatten_dict

    from agent.evaluate import load_policy

    run = tmp_path / "r"
    argv = ["train", "--local", "--backend", "sbx", "--action", "structure", "--observe", "heights+tip",
            "--play-length", "3", "--plays", "2", "--learning-starts", "4", "--batch-size", "8", "--no-progress",
            "--critic-relative", "tip", "--critic-layer-norm", "--run-dir", str(run)]
    assert main(argv) == 0
    assert json.loads((run / "run.json").read_text())["sac_critic_layer_norm"] is True

    def norms(model: Any) -> list[str]:
        return ["/".join(k) for k in flatten_dict(model.policy.qf_state.params) if "LayerNorm" in "/".join(k)]

    model = load_policy(run)
    assert norms(model) and not [k for k in flatten_dict(model.policy.actor_state.params) if "LayerNorm" in str(k)]
    assert main(["train", "--resume", "--run-dir", str(run), "--plays", "3", "--no-progress"]) == 0
    assert norms(load_policy(run)) == norms(model)
    plain = tmp_path / "p"
    assert main([*argv[:-3], "--run-dir", str(plain)]) == 0
    assert not norms(load_policy(plain))
    capsys.readouterr()  # the runs' logs
    with pytest.raises(SystemExit) as exc:
        main(["train", "--local", "--plays", "1", "--critic-layer-norm", "--run-dir", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith("deepbuilder train: expected backend sbx and algo sac with "
                                                  "--critic-layer-norm"), err
    assert not (tmp_path / "x").exists()
