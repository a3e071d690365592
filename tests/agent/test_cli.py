"""The ``deepbuilder`` CLI as a user meets it: every option explained, a clear word when the manager is not
there or a run is missing, Ctrl-C that keeps the run (a real subprocess and SIGINT), a resume that trains no
play twice, and a resume at the budget that says how to extend it."""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agent.cli import build_parser, main
from agent.logs import truncate_plays


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no subcommands")


def test_every_option_has_a_description() -> None:
    subs = _subparsers(build_parser())
    assert {"train", "precollect", "eval", "reproduce", "plot"} <= set(subs)
    for name, sub in subs.items():
        for action in sub._actions:
            if action.option_strings and action.dest != "help":
                assert action.help, f"{name} {action.option_strings} has no help"
        text = sub.format_help()
        assert "(default: runs/sac)" in text or name != "train"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_no_manager_says_what_to_do() -> None:
    url = f"http://127.0.0.1:{_free_port()}"
    with pytest.raises(SystemExit) as err:
        main(["train", "--plays", "1", "--manager-url", url])
    assert "make up" in str(err.value) and "--local" in str(err.value) and url in str(err.value)


@pytest.mark.parametrize(("option", "shown"), [("--select-episodes=-1", "-1"), ("--lr=0", "0.0"),
                                              ("--lr=-3e-4", "-0.0003")])
def test_reproduce_refuses_a_negative_selection_or_rate(tmp_path: Path, option: str, shown: str) -> None:
    with pytest.raises(SystemExit) as err:
        main(["reproduce", "case-a", "--out", str(tmp_path / "p"), option])
    assert "expected --select-episodes >= 0 and --lr > 0" in str(err.value) and shown in str(err.value)
    assert not (tmp_path / "p").exists()  # refused before anything ran


def test_plot_names_the_missing_run(tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    with pytest.raises(SystemExit) as err:
        main(["plot", f"SAC={missing}", "--out", str(tmp_path / "c.png")])
    assert str(missing) in str(err.value) and "plays.csv" in str(err.value)


def test_truncate_plays_keeps_the_checkpointed_plays(tmp_path: Path) -> None:
    path = tmp_path / "plays.csv"
    path.write_text("play,phase\n1,random\n1,train\n2,train\n3,train\n4,train\n")
    assert truncate_plays(path, 2) == 2
    assert path.read_text().splitlines() == ["play,phase", "1,random", "1,train", "2,train"]
    assert truncate_plays(path, 2) == 0


def _plays(run: Path) -> list[int]:
    with (run / "plays.csv").open(newline="") as fh:
        return [int(r["play"]) for r in csv.DictReader(fh)]


def test_ctrl_c_keeps_the_run_and_a_resume_trains_no_play_twice(tmp_path: Path) -> None:
    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "agent.cli", "--log-level", "WARNING", "train", "--local", "--plays", "40",
           "--run-dir", str(run), "--checkpoint-every", "100"]
    # started with SIGINT ignored, as a shell without job control starts `deepbuilder train &`: it still checkpoints
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    deadline = time.monotonic() + 120
    while not (run / "plays.csv").exists() or len(_plays(run)) < 3:
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.2)
    before = len(_plays(run))
    # a signal to a child that already ended is sent to nobody: say so rather than blame the handler
    assert proc.poll() is None, f"the run ended before the signal (at {before} plays): {proc.communicate()}"
    proc.send_signal(signal.SIGINT)
    out, errs = proc.communicate(timeout=120)
    assert proc.returncode == 130, (f"SIGINT sent at {before} plays, the run went on to {len(_plays(run))}", errs)
    assert "Traceback" not in errs
    assert "interrupted at play" in out and f"--resume --run-dir {run}" in out
    n = int(out.split("interrupted at play ")[1].split()[0])
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    assert state["plays"] == n and _plays(run) == list(range(1, n + 1))
    assert "/40" in errs  # the bar counts plays
    assert main(["--log-level", "WARNING", "train", "--resume", "--run-dir", str(run), "--plays", str(n + 2),
                 "--no-progress"]) == 0
    assert _plays(run) == list(range(1, n + 3))


def test_resume_at_the_budget_says_how_to_extend(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    assert main(["--log-level", "WARNING", "train", "--local", "--plays", "1", "--run-dir", str(run),
                 "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["--log-level", "WARNING", "train", "--resume", "--run-dir", str(run), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "already has 1 plays" in out and "--plays 1001" in out
    assert _plays(run) == [1]


def test_reward_option_reaches_the_env_kwargs() -> None:
    from agent.cli.common import env_kwargs

    parser = build_parser()
    named = env_kwargs(parser.parse_args(["train", "--local", "--reward", "stack"]))
    assert named["reward"] == "stack"
    mapping = env_kwargs(parser.parse_args(["train", "--local", "--reward", '{"growth_per_level": 0.5}']))
    assert mapping["reward"] == {"growth_per_level": 0.5}
    assert "reward" not in env_kwargs(parser.parse_args(["train", "--local"]))


def test_action_option_sets_the_scene_config() -> None:
    """--action over --config: the structure action is the pose mode with the structure-relative height, in either
    case's scene config; the config reaches a real scene (the in-process env answers with the pose action's TCP)."""
    import gymnasium as gym
    import numpy as np

    from agent.cli.common import env_kwargs

    parser = build_parser()
    kw = env_kwargs(parser.parse_args(["train", "--local", "--action", "structure", "--config", '{"max_blocks": 30}']))
    assert kw["config"] == {"max_blocks": 30, "action_mode": "pose", "pose_height": "structure"}
    assert env_kwargs(parser.parse_args(["train", "--local", "--action", "pose"]))["config"] == {"action_mode": "pose"}
    case_b = env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--action", "structure"]))
    assert case_b["config"] == {"action_mode": "pose", "pose_height": "structure"}  # the printing scene's keys too
    env = gym.make("deepbuilder/BlockStackingLocal-v0", **kw)
    try:
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.0], dtype=np.float32))
        assert info["tcp_pose"][2] == pytest.approx(0.04 + 0.005, abs=1e-3)  # half a block + the least clearance
    finally:
        env.close()


def test_observe_option_reaches_the_env_kwargs() -> None:
    """--observe: each case's choices, the envs' own lists; a case refuses the other's."""
    from agent.cli.common import OBSERVE_OF, env_kwargs
    from agent.envs.block_stacking import OBSERVATIONS
    from agent.envs.printing import OBSERVATIONS as PRINT_OBSERVATIONS

    assert OBSERVE_OF == {"a": OBSERVATIONS, "b": PRINT_OBSERVATIONS}
    parser = build_parser()
    assert env_kwargs(parser.parse_args(["train", "--local", "--observe", "heights+tip"]))["observe"] == "heights+tip"
    assert "observe" not in env_kwargs(parser.parse_args(["train", "--local"]))
    b = env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--observe", "encoded+objects"]))
    assert b["observe"] == "encoded+objects"
    with pytest.raises(SystemExit, match="expected --observe encoded or encoded\\+objects or encoded\\+objects\\+last "
                       "for case b"):
        env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--observe", "heights"]))
    with pytest.raises(SystemExit, match="for case a, got --observe encoded"):
        env_kwargs(parser.parse_args(["train", "--local", "--observe", "encoded"]))


def test_success_stack_reaches_case_a_only() -> None:
    from agent.cli.common import env_kwargs

    parser = build_parser()
    assert env_kwargs(parser.parse_args(["train", "--local", "--success-stack", "11"]))["success_stack"] == 11
    with pytest.raises(SystemExit, match="expected --success-stack with case a"):
        env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--success-stack", "11"]))


def test_play_length_sets_each_cases_actions_per_play() -> None:
    from agent.cli.common import env_kwargs
    from agent.train import TrainConfig

    parser = build_parser()
    a = env_kwargs(parser.parse_args(["train", "--local", "--play-length", "6"]))
    b = env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--play-length", "12"]))
    assert a["max_drops"] == 6 and b["max_actions"] == 12
    assert TrainConfig(algo="sac", plays=10, env_kwargs=a).drops_per_play == 6  # the schedule counts them
    with pytest.raises(SystemExit, match="between 1 and 1000 actions, got 0"):
        env_kwargs(parser.parse_args(["train", "--local", "--play-length", "0"]))


def test_aim_reaches_case_b_with_the_structure_action_only() -> None:
    from agent.cli.common import env_kwargs

    parser = build_parser()
    kw = env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--action", "structure", "--aim", "block"]))
    assert kw["aim"] == "block" and kw["config"]["pose_height"] == "structure"
    assert "aim" not in env_kwargs(parser.parse_args(["train", "--local", "--case", "b"]))
    with pytest.raises(SystemExit, match="expected --aim with case b"):
        env_kwargs(parser.parse_args(["train", "--local", "--aim", "block"]))
    with pytest.raises(SystemExit, match="add --action structure"):
        env_kwargs(parser.parse_args(["train", "--local", "--case", "b", "--aim", "block"]))


def test_the_parser_loads_no_simulation() -> None:
    """Building the parser (every command, ``--help``) imports neither pybullet nor the execution stack: the
    backend names are a list beside the backends, kept equal to them here."""
    from agent.cli.execute import BACKEND_NAMES
    from fabrication.executor import ROBOT_BACKENDS

    assert list(BACKEND_NAMES) == sorted(ROBOT_BACKENDS)
    code = ("import sys, agent.cli; agent.cli.build_parser(); "
            "print(sorted(m for m in ('pybullet', 'fabrication.executor', 'fabrication.robots') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
