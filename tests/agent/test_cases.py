"""The case table (:mod:`agent.cases`): which case an env id is, case A's columns, summary and curves exactly as
before the table, case B's, the paper's settings per case as ``TrainConfig`` resolves and records them, the CLI's
choice of env id, and ``plays.csv`` of either case through ``truncate_plays`` and the plots. No env is made."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pytest

from agent.cases import CASE_A, CASE_B, case_of, case_of_columns, default_text, seed_on_table
from agent.envs import ENV_IDS

#: case A's plays.csv header, as runs on disk have it
COLUMNS_A = ("play", "timesteps", "return", "max_tower_height", "final_tower_height", "max_stack_blocks",
             "final_stack_blocks", "collisions", "growths", "drops", "abandoned", "phase")
COLUMNS_B = ("play", "timesteps", "return", "final_segments", "printed", "max_height", "final_height", "height_gain",
             "final_covered_area", "covered_area_gain", "collisions", "actions", "abandoned", "segments_on_blocks",
             "segments_on_table", "outside_share", "tallest_height", "tallest_covered_area", "tallest_segments",
             "tallest_on_block", "fe_max_displacement", "fe_utilisation", "phase")
SUMMARY_A = ("mean_return", "mean_final_stack_blocks", "median_final_stack_blocks", "mean_max_stack_blocks",
             "max_stack_blocks", "mean_final_tower_height_m", "mean_max_tower_height_m", "mean_collisions")

#: an ``info["play"]`` of each case, as the envs put it at truncation
PLAY_A: dict[str, Any] = {"return": 1.23456789, "collisions": 3, "growths": 2, "max_tower_height": 0.16,
                          "max_stack_blocks": 2, "seconds": {}, "drops": 20, "final_tower_height": 0.08,
                          "final_stack_blocks": 1, "abandoned": False}
PLAY_B: dict[str, Any] = {"return": 4.5, "collisions": 7, "printed": 3, "max_height": 0.33, "start_height": 0.08,
                          "start_covered_area": 0.01, "seconds": {}, "actions": 30, "final_height": 0.31,
                          "final_covered_area": 0.025, "final_segments": 3, "abandoned": False}


def test_case_of_every_env_id() -> None:
    assert {i: case_of(i).name for i in ENV_IDS} == {
        "deepbuilder/BlockStacking-v0": "a", "deepbuilder/BlockStackingLocal-v0": "a",
        "deepbuilder/Printing-v0": "b", "deepbuilder/PrintingLocal-v0": "b",
        "deepbuilder/PrintingGoal-v0": "b", "deepbuilder/PrintingGoalLocal-v0": "b",
        "deepbuilder/BlockStackingGoal-v0": "a", "deepbuilder/BlockStackingGoalLocal-v0": "a",
    }
    for case in (CASE_A, CASE_B):
        assert set(case.env_ids) <= set(ENV_IDS) and all(case_of(i) is case for i in case.env_ids)
    assert (CASE_A.actions_per_play, CASE_B.actions_per_play) == (20, 30)
    assert CASE_B.actions_of({"max_actions": 5}) == 5 and CASE_A.actions_of({}) == 20


def test_case_a_is_as_it_was() -> None:
    assert CASE_A.columns == COLUMNS_A
    assert CASE_A.row(PLAY_A, 4, 80, "train") == {
        "play": 4, "timesteps": 80, "return": 1.234568, "max_tower_height": 0.16, "final_tower_height": 0.08,
        "max_stack_blocks": 2, "final_stack_blocks": 1, "collisions": 3, "growths": 2, "drops": 20, "abandoned": 0,
        "phase": "train",
    }
    abandoned = CASE_A.measures({"return": 0.5, "max_tower_height": 0.08, "max_stack_blocks": 1, "drops": 8,
                                 "abandoned": True})
    assert (abandoned["final_tower_height"], abandoned["final_stack_blocks"], abandoned["abandoned"]) == (0.08, 1, 1)
    rows = [CASE_A.eval_row(PLAY_A), CASE_A.eval_row(dict(PLAY_A, max_stack_blocks=4, final_stack_blocks=3))]
    summary = CASE_A.summary(rows)
    assert tuple(summary) == SUMMARY_A
    assert summary["max_stack_blocks"] == 4 and summary["median_final_stack_blocks"] == 2.0
    assert [k for k, _ in CASE_A.plot_measures] == ["return", "max_stack_blocks", "collisions"]
    assert CASE_A.logger_keys == ("return", "max_stack_blocks", "max_tower_height", "collisions", "growths",
                                  "abandoned")


def test_case_b_rows_summary_and_curves() -> None:
    assert CASE_B.columns == COLUMNS_B
    row = CASE_B.row(PLAY_B, 2, 60, "train")
    assert tuple(row) == COLUMNS_B
    assert row["height_gain"] == pytest.approx(0.23) and row["covered_area_gain"] == pytest.approx(0.015)
    assert (row["final_segments"], row["printed"], row["collisions"], row["actions"], row["abandoned"]) == (
        3, 3, 7, 30, 0)
    # a play abandoned after a worker fault has no final measures: what it printed and reached stand in
    cut = {k: v for k, v in PLAY_B.items() if not k.startswith("final_")} | {"actions": 8, "abandoned": True}
    m = CASE_B.measures(cut)
    assert (m["final_segments"], m["final_height"], m["covered_area_gain"], m["abandoned"]) == (3, 0.33, 0.0, 1)
    rows = [CASE_B.eval_row(PLAY_B), CASE_B.eval_row(dict(PLAY_B, final_segments=7))]
    summary = CASE_B.summary(rows)
    assert summary["mean_final_segments"] == 5.0 and summary["median_final_segments"] == 5.0
    assert summary["max_final_segments"] == 7 and summary["mean_collisions"] == 7.0
    assert summary["mean_final_height_m"] == pytest.approx(0.31)
    assert summary["mean_height_gain_m"] == pytest.approx(0.23)
    assert summary["mean_final_covered_area_m2"] == pytest.approx(0.025)
    assert [k for k, _ in CASE_B.plot_measures] == ["return", "final_segments", "collisions"]
    assert set(CASE_B.logger_keys) <= set(COLUMNS_B) and CASE_B.postfix(row) == {"seg": 3, "ret": "4.50"}
    assert CASE_B.screenshot_config_key == CASE_A.screenshot_config_key == "screenshots"
    assert (CASE_A.export_format, CASE_B.export_format) == (None, "glb")
    assert case_of_columns(COLUMNS_B) is CASE_B and case_of_columns(COLUMNS_A) is CASE_A


def test_case_b_rows_tell_a_structure_on_the_blocks_from_a_print_outside_the_field() -> None:
    built = {"final_segments_on_structure": 5, "final_segments_on_table": 2, "final_volume_inside": 0.003,
             "final_volume_outside": 0.001, "final_tallest_height": 0.49, "final_tallest_covered_area": 0.002,
             "final_tallest_segments": 5, "final_tallest_on_block": True, "start_tallest_height": 0.09}
    row = CASE_B.row(PLAY_B | built, 2, 60, "train")
    assert (row["segments_on_blocks"], row["segments_on_table"], row["tallest_segments"]) == (5, 2, 5)
    assert row["outside_share"] == pytest.approx(0.25) and row["tallest_on_block"] == 1
    # an abandoned play (or one logged before these measures): the start's tallest structure, nothing on blocks
    old = CASE_B.row(PLAY_B | {"start_tallest_height": 0.09}, 2, 60, "train")
    assert (old["tallest_height"], old["segments_on_blocks"], old["outside_share"]) == (0.09, 0, 0.0)
    rows = [CASE_B.eval_row(PLAY_B | built), CASE_B.eval_row(PLAY_B | built | {"final_tallest_height": 0.29})]
    summary = CASE_B.summary(rows)
    assert summary["median_tallest_height_m"] == pytest.approx(0.39)
    assert summary["mean_segments_on_blocks"] == 5.0 and summary["mean_outside_share"] == pytest.approx(0.25)
    # the FE measures: NaN where the FE did not run, the mean over the episodes it ran in
    assert math.isnan(summary["mean_fe_utilisation"]) and math.isnan(row["fe_utilisation"])
    fe = [CASE_B.eval_row(PLAY_B | built | {"final_fe_utilisation": u, "final_fe_max_displacement": 0.001})
          for u in (0.5, 1.5)] + [CASE_B.eval_row(PLAY_B | built)]
    s = CASE_B.summary(fe)
    assert (s["mean_fe_utilisation"], s["share_fe_holding"], s["mean_fe_max_displacement_m"]) == (1.0, 0.5, 0.001)


def test_a_plays_csv_from_before_new_columns_keeps_its_header(tmp_path: Path) -> None:
    from agent.logs import AppendCSVOutputFormat

    path = tmp_path / "plays.csv"
    old = [c for c in COLUMNS_B if c not in ("segments_on_blocks", "tallest_height")]
    path.write_text(",".join(old) + "\n")
    out = AppendCSVOutputFormat(path, columns=CASE_B.columns)
    out.write(CASE_B.row(PLAY_B, 1, 30, "train"), {})
    out.close()
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == old and rows[0]["final_segments"] == "3" and rows[0]["phase"] == "train"


def test_seed_on_table_default_is_the_scenes() -> None:
    from simulation.worker.scenes.printing_spec import PrintingConfig

    assert seed_on_table({}) is PrintingConfig().seed_on_table is True
    assert seed_on_table({"config": {"seed_on_table": False}}) is False


RESOLVED = ("drops_per_play", "learning_rate", "net_arch", "gamma", "batch_size", "tau", "sac_actions_per_update",
            "sac_gradient_steps_per_action", "td3_actions_per_update", "td3_gradient_steps_per_update")


def settings(**kwargs: Any) -> tuple[Any, ...]:
    from agent.train import TrainConfig

    cfg = TrainConfig(**kwargs)
    return tuple(getattr(cfg, k) for k in RESOLVED)


def test_train_config_resolves_the_papers_settings_per_case() -> None:
    b = "deepbuilder/PrintingLocal-v0"
    no_seed = {"config": {"seed_on_table": False}}
    case_a = (20, 3e-4, [256, 256], 0.99, 256, 0.005, 200, 1.0, 800, 500)
    assert settings(algo="sac") == settings(algo="td3") == settings(algo="sac", env_id="deepbuilder/BlockStacking-v0")
    assert settings(algo="sac") == case_a
    assert settings(algo="sac", env_id=b) == (30, 3e-4, [432, 360], 0.9, 128, 0.05, 600, 1.0, 600, 600)
    assert settings(algo="sac", env_id=b, env_kwargs=no_seed) == (30, 3e-4, [432, 360], 0.99, 256, 0.005, 600, 1.0,
                                                                  600, 600)
    assert settings(algo="td3", env_id=b) == settings(algo="td3", env_id=b, env_kwargs=no_seed) == (
        30, 3e-4, [432, 360], 0.99, 256, 0.005, 600, 1.0, 600, 600)
    assert settings(algo="tqc", backend="sbx", env_id=b)[3:6] == (0.9, 128, 0.05)  # on SAC's settings
    # what is given stays; the env's own actions per play count
    given = settings(algo="sac", env_id=b, gamma=0.5, batch_size=16, tau=0.1, learning_rate=1e-3, net_arch=[8])
    assert given[1:6] == (1e-3, [8], 0.5, 16, 0.1)
    assert settings(env_id=b, env_kwargs={"max_actions": 5})[0] == 5
    assert settings(env_kwargs={"max_drops": 5})[0] == 5 and settings(drops_per_play=7)[0] == 7


def test_schedule_of_case_b() -> None:
    from agent.train import TrainConfig, _schedule

    b = "deepbuilder/PrintingLocal-v0"
    assert _schedule(TrainConfig(algo="sac", env_id=b)) == (600, 600)
    assert _schedule(TrainConfig(algo="td3", env_id=b)) == (600, 600)
    assert _schedule(TrainConfig(algo="sac", env_id=b, n_envs=2)) == (300, 600)
    # reproduce --gradient-steps-per-action: the replay ratio, a quarter of the gradient steps on the same data
    assert _schedule(TrainConfig(algo="sac", env_id=b, sac_gradient_steps_per_action=0.25)) == (600, 150)


def test_reproduce_takes_the_replay_ratio_and_refuses_a_bad_one(tmp_path: Path) -> None:
    from agent.cli.main import main

    with pytest.raises(SystemExit, match=r"expected --gradient-steps-per-action in \(0, 20\], got 0.0"):
        main(["reproduce", "case-b", "--local", "--gradient-steps-per-action", "0", "--out", str(tmp_path / "r")])
    assert not (tmp_path / "r").exists()


def test_run_json_keeps_the_resolved_settings_and_old_ones_load(tmp_path: Path) -> None:
    from agent.train import TrainConfig

    path = tmp_path / "run.json"
    TrainConfig(env_id="deepbuilder/PrintingLocal-v0").save(path)
    saved = json.loads(path.read_text())
    assert (saved["gamma"], saved["batch_size"], saved["tau"], saved["net_arch"], saved["drops_per_play"]) == (
        0.9, 128, 0.05, [432, 360], 30)
    # the run is the folder that holds the run.json (a copied run trains into the copy, issue 32)
    assert TrainConfig.load(path) == TrainConfig(env_id="deepbuilder/PrintingLocal-v0", run_dir=str(tmp_path))
    # a case A run.json of before the case table (every setting written out, a different batch given then)
    old = asdict(TrainConfig())
    old.update(batch_size=32, drops_per_play=20)
    path.write_text(json.dumps(old))
    loaded = TrainConfig.load(path)
    assert (loaded.batch_size, loaded.gamma, loaded.net_arch, loaded.drops_per_play) == (32, 0.99, [256, 256], 20)
    # one of even older days, without the settings: the case's
    path.write_text(json.dumps({"algo": "sac", "run_dir": "runs/x", "env_id": "deepbuilder/BlockStacking-v0"}))
    assert TrainConfig.load(path).tau == 0.005


def test_cli_picks_the_cases_env(tmp_path: Path) -> None:
    from agent.cli import build_parser
    from agent.cli.common import env_kwargs, resolve_env

    def env_of(*argv: str) -> str:
        args = build_parser().parse_args(list(argv))
        return resolve_env(args.env, getattr(args, "case_study", None), args.local, args.default_env)

    assert env_of("train", "--case", "b", "--local") == "deepbuilder/PrintingLocal-v0"
    assert env_of("train", "--case", "b") == "deepbuilder/Printing-v0"
    assert env_of("train", "--local") == "deepbuilder/BlockStackingLocal-v0"
    assert env_of("eval", "--random") == "deepbuilder/BlockStacking-v0"
    assert env_of("precollect", "--case", "a") == "deepbuilder/BlockStacking-v0"
    assert env_of("train", "--env", "deepbuilder/Printing-v0", "--local") == "deepbuilder/PrintingLocal-v0"
    assert env_of("train", "--env", "deepbuilder/PrintingGoal-v0", "--local") == "deepbuilder/PrintingGoalLocal-v0"
    assert env_of("train", "--env", "deepbuilder/BlockStackingGoal-v0", "--local") == \
        "deepbuilder/BlockStackingGoalLocal-v0"
    assert env_of("train", "--env", "deepbuilder/PrintingLocal-v0", "--case", "b") == "deepbuilder/PrintingLocal-v0"
    with pytest.raises(SystemExit, match="expected --env of case a with --case a"):
        env_of("train", "--env", "deepbuilder/Printing-v0", "--case", "a")
    kw = env_kwargs(build_parser().parse_args(["train", "--case", "b", "--local", "--screenshots", "--config",
                                               '{"encoder": "cp1"}']))
    assert kw == {"config": {"encoder": "cp1", "screenshots": True}}
    assert "manager_url" in env_kwargs(build_parser().parse_args(["train", "--case", "b"]))
    # reproduce stays case A
    assert env_of("reproduce", "case-a") == "deepbuilder/BlockStackingLocal-v0"
    from agent.cli import main

    with pytest.raises(SystemExit, match="expected an env of case a"):
        main(["reproduce", "case-a", "--env", "deepbuilder/PrintingLocal-v0", "--out", str(tmp_path / "r")])


def test_cli_help_gives_each_cases_defaults() -> None:
    import argparse

    from agent.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    text = " ".join(sub.choices["train"].format_help().split())
    assert "b: SAC 0.9 (0.99 without seed_on_table), TD3 0.99" in text
    assert "b: SAC 128 (256 without seed_on_table), TD3 256" in text and "0.0003 in both cases" in text
    assert "30 prints in case b" in text
    assert default_text("net_arch") == "a: [256, 256]; b: [432, 360]"


def write_plays(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(columns))
        w.writeheader()
        w.writerows(rows)


def test_plays_csv_of_case_b_truncates_reads_and_plots(tmp_path: Path) -> None:
    from agent.logs import PlayRecorder, truncate_plays
    from agent.plots import plot_runs, read_plays

    run = tmp_path / "b"
    run.mkdir()
    rec = PlayRecorder(run / "plays.csv", phase="train", case=CASE_B)
    for k in range(6):
        rec.record(dict(PLAY_B, final_segments=k, collisions=30 - k), timesteps=30 * (k + 1))
    rec.close()
    with (run / "plays.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames or ()) == COLUMNS_B
        assert [int(r["final_segments"]) for r in reader] == list(range(6))
    assert truncate_plays(run / "plays.csv", 4) == 2
    cols = read_plays(run)
    assert list(cols["final_segments"]) == [0, 1, 2, 3] and list(cols["play"]) == [1, 2, 3, 4]
    assert not cols["random"].any() and list(cols["collisions"]) == [30, 29, 28, 27]
    png = plot_runs({"SAC": run}, tmp_path / "b.png", window=2)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a case A run beside it: one case per figure
    a = tmp_path / "a"
    a.mkdir()
    write_plays(a / "plays.csv", COLUMNS_A, [CASE_A.row(PLAY_A, 1, 20, "train")])
    assert set(read_plays(a)) == {"play", "return", "max_tower_height", "collisions", "max_stack_blocks", "random"}
    with pytest.raises(ValueError, match="one case study"):
        plot_runs({"B": run, "A": a}, tmp_path / "mixed.png")
