"""SAC's actor aiming relative to the state (``--actor-relative``, :class:`agent.critic_features.
AnchoredSquashedGaussianActor`): with its mean head zeroed it aims exactly at what the observation locates, as the
constant of its frame (:class:`agent.baselines.RelativeConstantPolicy`) does; an untrained one aims near the target
where the plain actor does not; real sbx training keeps the aim and saves and loads the actor; the CLI's one-line
errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import flax
import jax
import numpy as np
import pytest

from agent import learners
from agent.baselines import RelativeConstantPolicy
from agent.cli import main
from tests.agent.test_critic_features import AimEnv

PAIRS = [[20, 0], [21, 1]]


def _model(relative: bool, steps: int = 0, critic: bool = False) -> Any:
    from agent.critic_features import actor_policy_kwargs, policy_kwargs

    kwargs: dict[str, Any] = {"net_arch": [64, 64], **(actor_policy_kwargs(PAIRS) if relative else {}),
                              **(policy_kwargs(PAIRS) if critic else {})}
    model = learners.algo_class("sbx", "sac")("MlpPolicy", AimEnv(), learning_starts=100, seed=0, verbose=0,
                                              ent_coef=0.01, batch_size=64, learning_rate=1e-3, policy_kwargs=kwargs)
    if steps:
        model.learn(steps)
    return model


def _aim_errors(policy: Any) -> np.ndarray:
    env, errors = AimEnv(), []
    for s in range(50):
        obs, _ = env.reset(seed=1000 + s)
        errors.append(float(np.linalg.norm(policy(obs) - obs[20:])))
    return np.asarray(errors)


def _mean(model: Any) -> Any:
    return lambda obs: model.predict(obs, deterministic=True)[0]


def test_a_zero_output_aims_at_the_anchor_as_the_constant_of_its_frame_does() -> None:
    model = _model(True)
    params = flax.core.unfreeze(model.policy.actor_state.params)
    head = params["params"]["Dense_2"]  # two hidden layers, then the mean
    head["kernel"], head["bias"] = np.zeros_like(head["kernel"]), np.zeros_like(head["bias"])
    model.policy.actor_state = model.policy.actor_state.replace(params=flax.core.freeze(params))
    assert _aim_errors(_mean(model)).max() < 1e-4  # AimEnv's targets lie within +-0.8, inside the anchor's clip
    constant = RelativeConstantPolicy(np.zeros(2), PAIRS)
    env = AimEnv()
    for s in range(5):
        obs, _ = env.reset(seed=s)
        assert np.allclose(constant.act(obs), _mean(model)(obs), atol=1e-4)
    shifted = RelativeConstantPolicy(np.array([0.3, 0.0]), PAIRS).act(obs)
    assert shifted[0] > obs[20] and np.isclose(shifted[1], obs[21], atol=1e-6)


def test_an_anchored_actor_aims_near_the_target_before_and_after_training(tmp_path: Path) -> None:
    plain, anchored = _aim_errors(_mean(_model(False))), _aim_errors(_mean(_model(True)))
    assert np.median(anchored) < 0.5 * np.median(plain), (np.median(anchored), np.median(plain))
    model = _model(True, steps=1500, critic=True)  # the critic relative too: a plain one drifts it off (0.4)
    trained = _aim_errors(_mean(model))
    assert np.median(trained) < 0.1, np.median(trained)
    model.save(tmp_path / "m.zip")
    loaded = learners.algo_class("sbx", "sac").load(tmp_path / "m.zip")
    assert np.allclose(_aim_errors(_mean(loaded)), trained, atol=1e-5)
    env = AimEnv()
    obs, _ = env.reset(seed=1)
    assert not np.allclose(jax.device_get(loaded.predict(obs, deterministic=True)[0]), 0.0)


def test_one_anchor_per_action_value() -> None:
    with pytest.raises(ValueError, match="one observation value per action value"):
        learners.check_actor_pairs("sbx", "sac", [[20, 0], [22, 0]])
    with pytest.raises(ValueError, match="backend sbx and algo sac with a relative actor"):
        learners.check_actor_pairs("sb3", "sac", PAIRS)
    learners.check_actor_pairs("sbx", "sac", PAIRS, 22, 2)


@pytest.mark.parametrize("argv, expected", [
    (["--actor-relative", "tip", "--backend", "sbx"], "deepbuilder train: expected case a with --observe heights+tip "
                                                      "for --actor-relative tip"),
    (["--actor-relative", "tip", "--observe", "heights+tip"], "deepbuilder train: expected backend sbx and algo sac "
                                                              "with a relative actor"),
    (["--actor-relative", "144:0,145:0", "--backend", "sbx"], "deepbuilder train: expected one observation value "
                                                             "per action value"),
])
def test_the_cli_refuses_a_bad_relative_actor_in_one_line(argv: list[str], expected: str, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--local", "--plays", "1", "--run-dir", str(tmp_path / "r"), "--no-progress", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(expected) and len(err.splitlines()) == 1, err
    assert not (tmp_path / "r").exists()


def test_a_case_a_run_trains_with_both_relative_and_keeps_them_on_resume(tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    from agent.critic_features import AnchoredSquashedGaussianActor, RelativeVectorCritic
    from agent.evaluate import load_policy

    run = tmp_path / "r"
    argv = ["train", "--local", "--backend", "sbx", "--action", "structure", "--observe", "heights+tip",
            "--play-length", "3", "--plays", "2", "--learning-starts", "4", "--batch-size", "8", "--no-progress",
            "--critic-relative", "tip", "--actor-relative", "tip", "--run-dir", str(run)]
    assert main(argv) == 0
    cfg = json.loads((run / "run.json").read_text())
    assert cfg["sac_actor_relative"] == [[144, 0], [145, 1]] == cfg["sac_critic_relative"]
    model = load_policy(run)
    assert isinstance(model.policy.actor, AnchoredSquashedGaussianActor) and model.policy.actor.pairs
    assert isinstance(model.policy.qf, RelativeVectorCritic)
    with pytest.raises(SystemExit) as exc:
        main(["train", "--resume", "--run-dir", str(run), "--actor-relative", "144:0", "--plays", "3"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "expected --actor-relative to give [[144, 0], [145, 1]]" in err, err
    assert main(["train", "--resume", "--run-dir", str(run), "--plays", "3", "--no-progress"]) == 0


def _penalised(offset: bool, coef: float = 0.5) -> Any:
    from agent.critic_features import actor_policy_kwargs, policy_kwargs

    kwargs: dict[str, Any] = {"net_arch": [64, 64], **actor_policy_kwargs(PAIRS), **policy_kwargs(PAIRS)}
    cls = learners.algo_class("sbx", "sac", coef, PAIRS if offset else ())
    model = cls("MlpPolicy", AimEnv(), learning_starts=100, seed=0, verbose=0, ent_coef=0.01, batch_size=64,
                learning_rate=1e-3, policy_kwargs=kwargs)
    model.learn(1500)
    return model


def test_the_mean_penalty_on_the_offset_keeps_the_aim_where_the_penalty_on_the_mean_pulls_it_to_the_centre() -> None:
    from agent.mean_reg import penalised_mean

    obs = jax.numpy.asarray(np.random.default_rng(0).uniform(-0.8, 0.8, (4, 22)), dtype=jax.numpy.float32)
    mu = jax.numpy.arctanh(obs[:, 20:22])  # a zero offset: nothing to penalise
    assert np.abs(np.asarray(penalised_mean(mu, obs, tuple(map(tuple, PAIRS))))).max() < 1e-5
    assert np.allclose(np.asarray(penalised_mean(mu, obs, ())), np.asarray(mu))
    on_mean, on_offset = (np.median(_aim_errors(_mean(_penalised(off)))) for off in (False, True))
    assert on_offset < 0.1 and on_mean > 2 * on_offset, (on_offset, on_mean)


def test_the_offset_penalty_needs_a_coefficient_and_an_anchored_actor(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["train", "--local", "--plays", "1", "--run-dir", str(tmp_path / "r"), "--no-progress", "--backend", "sbx",
              "--observe", "heights+tip", "--mean-reg", "0.1", "--mean-reg-offset"])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("deepbuilder train: expected --mean-reg-offset with --mean-reg > 0 and --actor-relative"), err
    assert not (tmp_path / "r").exists()
