"""Named plans (``--plan``, :mod:`agent.plans`): the flags a figure was measured with, first, the user's flags over
them; the plan ``stack`` is the command of the run behind its figure; a real ``train --plan stack`` run records the
plan's settings (the replay ratio included, which ``train`` now takes); one-line errors for a wrong name."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from agent.cli import main
from agent.cli.main import build_parser
from agent.plans import PLANS, expand, plan_for

ROOT = Path(__file__).resolve().parents[2]
#: what one run of a plan sets for itself, not the plan's learning settings
RUN_OWN = {"seeds", "first_seed", "plays", "precollect", "eval_every", "eval_episodes", "random_episodes",
           "select_episodes", "best_constant", "no_progress", "jobs", "out", "local", "plan", "reward"}


def parsed(argv: list[str]) -> dict[str, object]:
    return {k: v for k, v in vars(build_parser().parse_args(argv)).items() if k not in RUN_OWN and k != "fn"}


def script_argv(path: Path) -> list[str]:
    """The ``agent.cli`` arguments of a run script's ``python -m agent.cli ...`` line (continuations joined)."""
    text = path.read_text().replace("\\\n", " ")
    line = next(x for x in text.splitlines() if "-m agent.cli" in x)
    words = shlex.split(line.split(">")[0])
    return words[words.index("agent.cli") + 1:]


def test_the_stack_plan_is_the_command_of_its_figure() -> None:
    """bench/results/case_a_critic/straight_down/a30_nc5.sh (11.0 on every seed) with its reward written as the
    preset ``tall``: the plan parses to the same learning settings."""
    from agent.rewards import PRESETS, RewardParams, params_from

    run = script_argv(ROOT / "bench/results/case_a_critic/straight_down/a30_nc5.sh")
    reward = json.loads(run[run.index("--reward") + 1])
    assert params_from(reward, PRESETS, RewardParams) == params_from("tall", PRESETS, RewardParams)
    planned = expand(["reproduce", "case-a", "--plan", "stack"], "reproduce", "a", "stack")
    assert parsed(planned) == parsed(run)


def test_flags_given_override_the_plan_wherever_they_stand() -> None:
    for argv in (["reproduce", "case-a", "--plan", "stack", "--lr", "3e-4", "--n-critics", "3"],
                 ["reproduce", "--lr", "3e-4", "--plan", "stack", "--n-critics", "3", "case-a"]):
        args = build_parser().parse_args(expand(argv, "reproduce", "a", "stack"))
        assert (args.lr, args.n_critics, args.straight_down, args.backend, args.algos) == (3e-4, 3, True, "sbx",
                                                                                           ["sac"])
    args = build_parser().parse_args(expand(["train", "--case", "b", "--plan", "sense", "--config", "{}"], "train",
                                            "b", "sense"))
    assert (args.algo, args.critic_relative, args.config, args.gradient_steps_per_action) == ("sac", "objects", "{}",
                                                                                              0.25)


def test_every_plan_parses_for_both_commands() -> None:
    for (case, name), plan in PLANS.items():
        for command in ("reproduce", "train"):
            head = [command, f"case-{case}"] if command == "reproduce" else [command, "--case", case]
            args = build_parser().parse_args(expand([*head, "--plan", name], command, case, name))
            assert args.plan == name
        assert plan_for(case, name) is plan


def test_a_train_run_with_a_plan_records_its_settings(tmp_path: Path) -> None:
    run = tmp_path / "r"
    assert main(["train", "--plan", "stack", "--local", "--play-length", "3", "--learning-starts", "3",
                 "--batch-size", "4", "--plays", "2", "--no-progress", "--run-dir", str(run)]) == 0
    cfg = json.loads((run / "run.json").read_text())
    assert (cfg["backend"], cfg["algo"], cfg["n_critics"], cfg["sac_gradient_steps_per_action"]) == ("sbx", "sac", 5,
                                                                                                      0.25)
    assert cfg["env_kwargs"]["straight_down"] is True and cfg["env_kwargs"]["success_stack"] == 11
    assert cfg["sac_critic_relative"] and cfg["sac_actor_relative"] and cfg["sac_critic_layer_norm"]


@pytest.mark.parametrize(("argv", "start"), [
    (["reproduce", "case-a", "--plan", "nope"], "deepbuilder reproduce: expected --plan paper or stack for case a, "
     "got 'nope'"),
    (["train", "--plan", "sense"], "deepbuilder train: expected --plan paper or stack for case a, got 'sense'; sense "
     "is a plan of case b: add --case b"),
    (["reproduce", "case-a", "--gradient-steps-per-action", "0"], "deepbuilder reproduce: expected "
     "--gradient-steps-per-action in (0, 20], got 0.0"),
    (["train", "--local", "--gradient-steps-per-action", "21"], "deepbuilder train: expected "
     "--gradient-steps-per-action in (0, 20], got 21.0"),
])
def test_one_line_errors(argv: list[str], start: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out" if argv[0] == "reproduce" else "--run-dir", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert exc.value.code == 2 and err.startswith(start) and "\n" not in err, err
