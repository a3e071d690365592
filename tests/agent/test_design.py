"""``deepbuilder design`` (issue 35): the README's hand-written brief goes from JSON to a checked robot program in
one command -- plan.json with the exact check met, every segment's tool path, a picture, GLB and .3dm, and a
program that ``deepbuilder execute --dry-run`` ran to the end building as many segments; a bad brief is one line,
exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agent.cli.main import main

BRIEF = Path(__file__).parents[2] / "examples" / "briefs" / "column.json"


def test_the_example_brief_becomes_a_checked_program(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "design"
    code = main(["design", str(BRIEF), "--out", str(out), "--planner", "scripted", "--config",
                 '{"material": "rigid"}'])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["met"] is True and summary["execute"] == "finished"
    plan = json.loads((out / "plan.json").read_text())
    assert plan["check"]["success"] and plan["check"]["top"] >= 0.25
    assert plan["segments_printed"] == len(plan["segments"]) >= 2
    paths = json.loads((out / "toolpaths.json").read_text())
    assert len(paths) == plan["segments_printed"] and all(len(p["positions"]) > 10 for p in paths)
    assert (out / "structure.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "structure.glb").read_bytes()[:4] == b"glTF" and (out / "structure.3dm").stat().st_size > 100
    ex = plan["execute"]
    # the dry run acts after the executor's own P1/P2 calls; they leave the arm elsewhere than the design's acts
    # did, and the print height once read the arm as structure (a dry run built 4 segments where the plan had 3):
    # the same structure now
    assert ex["exit_code"] == 0 and ex["segments"] == ex["planned_segments"] == plan["segments_printed"]
    assert len(ex["statuses"]) == len(plan["actions"])
    from agent.briefs.program import ProgramPolicy
    from agent.evaluate import load_policy

    policy = load_policy(out)  # what deepbuilder execute OUT loads
    assert isinstance(policy, ProgramPolicy) and policy.predict(None)[0].tolist() == pytest.approx(plan["actions"][0])
    assert summary["dry_run"].startswith(f"deepbuilder execute {out} --dry-run --seed 0")
    with pytest.raises(SystemExit) as again:  # a design is not written over without --force
        main(["design", str(BRIEF), "--out", str(out), "--no-execute"])
    assert again.value.code == 2


@pytest.mark.parametrize(("brief", "message"), [
    ('{"name": "x", "kind": "column", "at": [-0.8, 0], "height": 0.9}', "expected height to be valid"),
    ("nowhere.json", "expected a brief file, a JSON object or a library brief"),
])
def test_a_bad_brief_is_exit_2_in_one_line(brief: str, message: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["design", brief, "--out", str(tmp_path / "d")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("deepbuilder design: ") and message in err and "\n" not in err
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("flags, expected", [
    (["--resample-on-fail"], "expected --resample-on-fail with --model"),
    (["--step-on-fail"], "expected --step-on-fail with --model"),
    (["--critic-select"], "expected --critic-select with --model"),
    (["--model", str(BRIEF), "--resample-on-fail", "--step-on-fail"], "expected one retry"),
])
def test_a_retry_without_a_model_or_two_retries_are_exit_2(flags: list[str], expected: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["design", str(BRIEF), "--out", str(tmp_path / "d"), *flags])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "d").exists()


def test_the_planner_on_two_instances_designs_the_plan_of_one(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    plans = []
    for n in (1, 2):
        out = tmp_path / f"d{n}"
        assert main(["design", str(BRIEF), "--out", str(out), "--instances", str(n), "--no-execute", "--config",
                     '{"material": "rigid"}']) == 0
        plans.append(json.loads((out / "plan.json").read_text()))
    assert plans[1]["instances"] == 2 and plans[1]["check"]["success"]
    assert plans[0]["actions"] == plans[1]["actions"] and plans[0]["simulated_actions"] == plans[1]["simulated_actions"]
    with pytest.raises(SystemExit) as exc:
        main(["design", str(BRIEF), "--out", str(tmp_path / "d0"), "--instances", "0"])
    assert exc.value.code == 2 and "expected --instances 1 or more" in capsys.readouterr().err
    assert not (tmp_path / "d0").exists()
