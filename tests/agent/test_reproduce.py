"""``deepbuilder reproduce case-a`` at a tiny size: every step runs, the report says what was measured, a second
call runs nothing again, a stopped plan continues where it stopped, and other settings are refused. ``reproduce
case-b`` through the CLI: the printing scene's plan, scored by the segments printed."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from agent.reproduce import EVAL_SEED, ReproduceConfig, reproduce
from agent.reproduce_report import interval, read_evals, run_dir


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> tuple[ReproduceConfig, dict]:
    cfg = ReproduceConfig(out=str(tmp_path_factory.mktemp("rep")), seeds=2, algos=["sac"], plays=2,
                          precollect_plays=1, eval_every=1, eval_episodes=1, random_episodes=2, jobs=2)
    return cfg, reproduce(cfg, progress=False)


def test_every_step_ran_and_is_reported(plan: tuple[ReproduceConfig, dict]) -> None:
    cfg, report = plan
    out = Path(cfg.out)
    assert (out / "data" / "random.npz").exists()  # one shared set of random plays
    for seed in (0, 1):
        rd = run_dir(cfg, "sac", seed)
        assert [r["phase"] for r in _rows(rd / "plays.csv")] == ["train", "train"]
        evals = read_evals(rd / "evals.csv")
        assert sorted(evals) == [0, 1, 2] and all(len(v) == 1 for v in evals.values())
        assert evals[2][0]["seed"] == EVAL_SEED  # held-out seeds
        assert json.loads((rd / "run.json").read_text())["seed"] == seed
    rnd = read_evals(out / "random" / "evals.csv")[0]
    assert [e["seed"] for e in rnd] == [EVAL_SEED, EVAL_SEED + 1]
    sac = report["algos"]["sac"]
    assert sac["seeds_done"] == [0, 1] and len(sac["median"]) == 3 and len(sac["iqm"]) == 3
    assert sum(sac["score_counts"].values()) == 2  # one final episode per seed
    finals = [e["final_stack_blocks"] for s in (0, 1) for e in read_evals(run_dir(cfg, "sac", s) / "evals.csv")[2]]
    assert report["case"] == "a" and sac["median"][0] == pytest.approx(np.median(finals))  # scored by the stack
    assert report["random"]["episodes"] == 2
    constant = read_evals(out / "constant" / "evals.csv")[0]  # the second baseline: deterministic, eval_episodes
    assert [e["seed"] for e in constant] == [EVAL_SEED] and report["constant"]["episodes"] == 1
    md = (out / "report.md").read_text()
    assert "| SAC | 2 |" in md and "| random | 2 episodes |" in md and "| constant middle action | 1 episodes |" in md
    returns = np.mean([e["return"] for s in (0, 1) for e in read_evals(run_dir(cfg, "sac", s) / "evals.csv")[2]])
    assert sac["return_per_play"] == pytest.approx(returns) and f"| {returns:.2f} |" in md
    assert (out / "curves.png").read_bytes()[:4] == b"\x89PNG"


def test_a_second_call_runs_nothing_again(plan: tuple[ReproduceConfig, dict]) -> None:
    cfg, _ = plan
    before = {p: p.read_bytes() for p in Path(cfg.out).rglob("*.csv")}
    reproduce(cfg, progress=False)
    after = {p: p.read_bytes() for p in Path(cfg.out).rglob("*.csv")}
    assert before == after


def test_a_stopped_plan_continues_where_it_stopped(plan: tuple[ReproduceConfig, dict]) -> None:
    cfg, _ = plan
    evals = run_dir(cfg, "sac", 1) / "evals.csv"
    rows = _rows(evals)
    with evals.open("w", newline="") as fh:  # as if stopped after the run's last checkpoint, before its last eval
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(r for r in rows if r["play"] != "2")
    plays = (run_dir(cfg, "sac", 1) / "plays.csv").read_bytes()
    reproduce(cfg, progress=False)
    assert sorted(read_evals(evals)) == [0, 1, 2]
    assert (run_dir(cfg, "sac", 1) / "plays.csv").read_bytes() == plays  # no play trained twice


def test_a_run_stopped_before_its_first_checkpoint_starts_anew(plan: tuple[ReproduceConfig, dict]) -> None:
    """No checkpoint: the run trains from nothing again, and neither its plays nor its evaluations after play 0 are
    logged twice (the untrained learner's evaluation stays: the same seed builds the same network)."""
    import shutil

    cfg, _ = plan
    rd = run_dir(cfg, "sac", 0)
    shutil.rmtree(rd / "checkpoint")
    rows = _rows(rd / "evals.csv")
    with (rd / "evals.csv").open("w", newline="") as fh:  # stopped after its evaluation at play 1, before play 2
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows({**r, "return": "999"} if r["play"] == "1" else r for r in rows if r["play"] != "2")
    reproduce(cfg, progress=False)
    assert [int(r["play"]) for r in _rows(rd / "plays.csv")] == [1, 2]
    again = _rows(rd / "evals.csv")
    assert [int(r["play"]) for r in again] == [0, 1, 2]
    assert "999" not in [r["return"] for r in again]  # play 1 evaluated again, on the run trained again


def test_other_settings_are_refused(plan: tuple[ReproduceConfig, dict]) -> None:
    """Another setting would mix two experiments in one folder; fewer plays than the plan's would drop runs' plays
    (more plays grow the plan: test_a_plan_grows_by_plays_...)."""
    cfg, _ = plan
    for change, match in (({"eval_episodes": 3}, "eval_episodes"), ({"plays": 1}, "fewer may not"),
                          ({"plays": 3, "learning_rate": 1e-4}, "learning_rate")):
        with pytest.raises(ValueError, match=match):
            reproduce(ReproduceConfig(**{**cfg.__dict__, **change}), progress=False)


def test_interval_median_and_iqm() -> None:
    scores = np.array([0.0, 1.0, 2.0, 3.0, 10.0])
    med, lo, hi = interval(scores, "median")
    assert med == 2.0 and lo <= med <= hi and lo < hi
    iqm, lo, hi = interval(scores, "iqm")
    assert iqm == pytest.approx(2.0) and lo <= iqm <= hi  # the mean of the middle three: 10 does not pull it
    assert interval(np.array([3.0, 3.0, 3.0]), "iqm") == (3.0, 3.0, 3.0)
    with pytest.raises(ValueError, match="median"):
        interval(scores, "mean")


def test_the_constant_baseline_stacks_in_pose_mode(tmp_path: Path) -> None:
    """With the pose action the middle action drops every block on the field's centre from mid height: a stack by
    itself (why the pose action's figures need this baseline beside the random one); in joint mode it does not."""
    from agent.evaluate import evaluate
    from agent.reproduce import ConstantPolicy

    pose = evaluate(ConstantPolicy(), "deepbuilder/BlockStackingLocal-v0",
                    {"config": {"action_mode": "pose"}, "max_drops": 6}, episodes=1, seed=EVAL_SEED)
    assert pose["episodes"][0]["final_stack_blocks"] >= 4
    joints = evaluate(ConstantPolicy(), "deepbuilder/BlockStackingLocal-v0", {"max_drops": 3}, episodes=1,
                      seed=EVAL_SEED)
    assert joints["episodes"][0]["final_stack_blocks"] == 0


def test_the_progress_bar_of_a_resumed_run_never_runs_backwards() -> None:
    """A resumed run drops the plays logged after its last checkpoint: the count falls below where the bar began,
    and the bar's rate and time left (counted from where it began) stay positive."""
    from tqdm import tqdm

    from agent.reproduce import advance

    bar = tqdm(total=100, initial=60, disable=False, file=open("/dev/null", "w"))  # noqa: SIM115
    try:
        bar.start_t -= 10.0  # ten seconds in
        advance(bar, 55)
        assert bar.n == 55 and bar.initial == 55
        advance(bar, 65)
        rate = bar.format_dict["rate"] or (bar.n - bar.initial) / bar.format_dict["elapsed"]
        assert rate > 0 and bar.initial == 55
        assert "-" not in tqdm.format_meter(**bar.format_dict)
    finally:
        bar.close()


def test_a_plan_grows_by_seeds_but_no_other_way(tmp_path: Path) -> None:
    """More seeds extend a plan (the runs there stay as they are, the new seeds run); fewer seeds are refused."""
    cfg = ReproduceConfig(out=str(tmp_path), seeds=1, algos=["sac"], plays=1, precollect_plays=1, eval_every=1,
                          eval_episodes=1, random_episodes=1, jobs=1)
    reproduce(cfg, progress=False)
    first = (run_dir(cfg, "sac", 0) / "plays.csv").read_bytes()
    more = ReproduceConfig(**{**cfg.__dict__, "seeds": 2})
    report = reproduce(more, progress=False)
    assert report["algos"]["sac"]["seeds_done"] == [0, 1]
    assert (run_dir(cfg, "sac", 0) / "plays.csv").read_bytes() == first  # seed 0 not trained again
    assert json.loads((tmp_path / "reproduce.json").read_text())["seeds"] == 2
    with pytest.raises(ValueError, match="more seeds or plays may be added"):
        reproduce(cfg, progress=False)


def test_a_plan_grows_by_plays_each_run_trained_on_from_its_checkpoint(tmp_path: Path) -> None:
    """More plays extend a plan: each run resumes from its checkpoint (its first plays and evaluations stay as they
    were) and is evaluated at the new end; fewer plays are refused."""
    cfg = ReproduceConfig(out=str(tmp_path), seeds=1, algos=["sac"], plays=1, precollect_plays=1, eval_every=1,
                          eval_episodes=1, random_episodes=1, jobs=1)
    reproduce(cfg, progress=False)
    rd = run_dir(cfg, "sac", 0)
    first_play = (rd / "plays.csv").read_text().splitlines()[:2]
    report = reproduce(ReproduceConfig(**{**cfg.__dict__, "plays": 2}), progress=False)
    assert report["algos"]["sac"]["seeds_done"] == [0]
    assert (rd / "plays.csv").read_text().splitlines()[:2] == first_play  # play 1 not trained again
    assert [int(r["play"]) for r in csv.DictReader((rd / "plays.csv").open())] == [1, 2]
    assert sorted(read_evals(rd / "evals.csv")) == [0, 1, 2]
    assert json.loads((tmp_path / "reproduce.json").read_text())["plays"] == 2
    with pytest.raises(ValueError, match="fewer may not"):
        reproduce(cfg, progress=False)


def test_a_plan_written_before_a_setting_existed_continues_at_its_default(plan: tuple[ReproduceConfig, dict]
                                                                          ) -> None:
    cfg, _ = plan
    path = Path(cfg.out) / "reproduce.json"
    saved = json.loads(path.read_text())
    older = {k: v for k, v in saved.items() if k != "sac_ent_coef"}  # as written before the setting was added
    path.write_text(json.dumps(older))
    before = {p: p.read_bytes() for p in Path(cfg.out).rglob("*.csv")}
    reproduce(cfg, progress=False)  # the default "auto" is what the older plan ran with: accepted
    assert {p: p.read_bytes() for p in Path(cfg.out).rglob("*.csv")} == before
    with pytest.raises(ValueError, match="sac_ent_coef"):
        path.write_text(json.dumps(older))
        reproduce(ReproduceConfig(**{**cfg.__dict__, "sac_ent_coef": "0.1"}), progress=False)


def test_reproduce_case_b_scores_the_segments_printed(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The CLI's case B plan on the real printing scene (rigid, one initial block, CP-1): its env, the evaluation
    columns of case B, per-seed scores that are the mean segments printed, the 7-value constant baseline, the
    report titled and labelled for case B; an env of the other case is refused."""
    from agent.cli import main

    config = {"initial_blocks": [1, 1], "encoder": "cp1", "material": "rigid"}
    out = tmp_path / "b"
    argv = ["--log-level", "WARNING", "reproduce", "case-b", "--seeds", "1", "--algos", "sac", "--plays", "1",
            "--precollect", "1", "--eval-every", "1", "--eval-episodes", "1", "--random-episodes", "2", "--jobs", "1",
            "--config", json.dumps(config), "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    plan = json.loads((out / "reproduce.json").read_text())
    assert plan["env_id"] == "deepbuilder/PrintingLocal-v0" and plan["precollect_plays"] == 1
    with (run_dir(ReproduceConfig(out=str(out)), "sac", 0) / "evals.csv").open(newline="") as fh:
        header = csv.DictReader(fh).fieldnames
    assert header == ["play", "episode", "seed", "return", "final_segments", "printed", "final_height_m",
                      "height_gain_m", "covered_area_gain_m2", "collisions", "segments_on_blocks", "segments_on_table",
                      "outside_share", "tallest_height_m", "tallest_segments", "tallest_covered_area_m2",
                      "fe_max_displacement_m", "fe_utilisation"]
    report = json.loads((out / "report.json").read_text())
    assert report["case"] == "b" and report["score"] == "final_segments"
    evals = read_evals(out / "sac_s0" / "evals.csv")
    assert sorted(evals) == [0, 1]
    assert report["algos"]["sac"]["per_seed"]["0"]["score"] == evals[1][0]["final_segments"]
    rnd = read_evals(out / "random" / "evals.csv")[0]
    assert report["random"]["score"] == pytest.approx(np.mean([e["final_segments"] for e in rnd]))
    assert report["random"]["printed"] == pytest.approx(np.mean([e["printed"] for e in rnd]))
    assert len(read_evals(out / "constant" / "evals.csv")[0]) == 1  # the zero action of case B's 7 values ran
    md = (out / "report.md").read_text()
    assert md.startswith("# Case B, 1 seeds x 1 plays from 1 random plays") and "median segments printed" in md
    assert "Evaluation segments printed (mean over episodes) per seed" in md
    table = [line for line in md.splitlines() if line.startswith("| ")]
    heading = [c.strip() for c in table[0].strip("|").split("|")]
    gain = heading.index("height gain (cm) (eval)")  # a tower and a low spread of as many segments differ here
    assert heading.index("covered-area gain (cm^2) (eval)") == gain + 1
    random_row = [c.strip() for c in next(r for r in table if r.startswith("| random")).strip("|").split("|")]
    assert float(random_row[gain]) == pytest.approx(100 * np.mean([e["height_gain_m"] for e in rnd]), abs=0.06)
    assert all(len(r.strip("|").split("|")) == len(heading) for r in table if not r.startswith("|---"))
    assert (out / "curves.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SystemExit, match="case b"):
        main([*argv[:4], "--env", "deepbuilder/BlockStackingLocal-v0", "--out", str(tmp_path / "a")])


KILLED_PARENT = """
import os, sys, time
sys.path.insert(0, {root!r})
from agent.reproduce import job_pool
pool = job_pool(1)
print(pool.submit(os.getpid).result(), flush=True)
pool.submit(time.sleep, 120)
time.sleep(120)
"""


def test_the_runs_end_with_a_killed_reproduce() -> None:
    # a reproduce killed by a signal used to leave its runs training on (and writing into their folders) beside
    # the next reproduce that continued the plan; its job processes now get SIGTERM when it dies
    root = str(Path(__file__).resolve().parents[2])
    parent = subprocess.Popen([sys.executable, "-c", KILLED_PARENT.format(root=root)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert parent.stdout is not None
        child = psutil.Process(int(parent.stdout.readline()))
        assert child.is_running() and child.ppid() == parent.pid
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and child.is_running() and child.status() != psutil.STATUS_ZOMBIE:
            time.sleep(0.1)
        assert not child.is_running() or child.status() == psutil.STATUS_ZOMBIE
    finally:
        if parent.poll() is None:
            os.kill(parent.pid, signal.SIGKILL)


def test_checkpoint_selection_scores_the_model_best_on_validation_seeds(tmp_path: Path) -> None:
    """With select_episodes every evaluated model is also scored on validation seeds apart from the held-out ones;
    best.json names the best (the earliest of a tie), its model is kept, and the report scores it held out."""
    from agent.evaluate import load_policy
    from agent.reproduce_report import SELECT_SEED, write_report

    cfg = ReproduceConfig(out=str(tmp_path), seeds=1, algos=["sac"], plays=2, precollect_plays=1, eval_every=1,
                          eval_episodes=1, random_episodes=1, jobs=1, select_episodes=2)
    reproduce(cfg, progress=False)
    rd = run_dir(cfg, "sac", 0)
    select = read_evals(rd / "select.csv")
    assert sorted(select) == [0, 1, 2]
    assert all([e["seed"] for e in rows] == [SELECT_SEED, SELECT_SEED + 1] for rows in select.values())
    validation = {p: np.mean([e["final_stack_blocks"] for e in rows]) for p, rows in select.items()}
    best = json.loads((rd / "best.json").read_text())
    assert best["play"] == min(p for p, v in validation.items() if v == max(validation.values()))
    # the run ended with its checkpoint: only the best model is kept, and it loads as the run's algorithm
    assert [p.name for p in (rd / "snapshots").iterdir()] == [f"play_{best['play']}.zip"]
    assert best["model"] == f"snapshots/play_{best['play']}.zip"
    kept, final = load_policy(rd / best["model"]), load_policy(rd)
    obs = np.zeros(final.observation_space.shape, dtype=np.float32)
    assert kept.predict(obs)[0].shape == final.predict(obs)[0].shape
    if best["play"] == 2:  # the snapshot of the last play is the final model
        assert np.allclose(kept.predict(obs)[0], final.predict(obs)[0])

    # make play 1 the best on validation (play 2 as good: the earlier wins) and play 2 the best held out
    rows = _rows(rd / "select.csv")
    with (rd / "select.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows({**r, "final_stack_blocks": "9" if r["play"] in ("1", "2") else "0"} for r in rows)
    evals = _rows(rd / "evals.csv")
    with (rd / "evals.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(evals[0]))
        w.writeheader()
        w.writerows({**r, "final_stack_blocks": {"0": "3", "1": "5", "2": "7"}[r["play"]]} for r in evals)
    report = write_report(cfg)
    chosen = report["algos"]["sac"]["selected"]["per_seed"][0]
    assert (chosen["play"], chosen["score"], chosen["validation_score"]) == (1, 5.0, 9.0)
    assert report["algos"]["sac"]["median"][0] == 7.0  # the final model's row is unchanged
    md = (tmp_path / "report.md").read_text()
    assert "| SAC, best on validation seeds | 1 | 5.00 [5.00, 5.00] |" in md and "5.00 (play 1)" in md

    # a resumed run drops the validation rows of plays it trains again, and best.json follows
    (rd / "evals.csv").write_text("".join(
        line for line in (rd / "evals.csv").read_text().splitlines(keepends=True) if not line.startswith("2,")))
    state = json.loads((rd / "checkpoint" / "state.json").read_text())
    (rd / "checkpoint" / "state.json").write_text(json.dumps({**state, "plays": 1}))
    reproduce(cfg, progress=False)
    assert sorted(read_evals(rd / "select.csv")) == [0, 1, 2]
    best = json.loads((rd / "best.json").read_text())
    assert best["play"] == 1 and best["validation_score"] == 9.0  # (its model was removed before the edit above)


def test_the_snapshots_kept_are_the_best_and_the_best_up_to_the_checkpoint(tmp_path: Path) -> None:
    from agent.reproduce import prune_snapshots, snapshot_path

    for play in (0, 25, 50, 75, 100):
        snapshot_path(tmp_path, play).parent.mkdir(exist_ok=True)
        snapshot_path(tmp_path, play).write_bytes(b"model")
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / "state.json").write_text(json.dumps({"plays": 50}))
    curve = {0: 3.0, 25: 6.0, 50: 6.0, 75: 8.0, 100: 2.0}
    assert prune_snapshots(tmp_path, curve) == [25, 75]  # 75 the best; 25 the best up to play 50, earliest of a tie
    assert sorted(p.name for p in (tmp_path / "snapshots").iterdir()) == ["play_25.zip", "play_75.zip"]
    (tmp_path / "checkpoint" / "state.json").write_text(json.dumps({"plays": 100}))
    assert prune_snapshots(tmp_path, curve) == [75]


def test_an_anchored_actors_plan_searches_the_best_constant_of_its_frame(tmp_path: Path) -> None:
    """With ``sac_actor_relative`` and ``best_constant`` the baselines gain the best constant in that actor's frame
    (its drop an offset from the observed tip), searched on training seeds and reported beside the absolute one."""
    from agent.reproduce import state_baselines
    from agent.reproduce_report import write_report

    kwargs = {"observe": "heights+tip", "max_drops": 2,
              "config": {"action_mode": "pose", "pose_height": "structure"}}
    cfg = ReproduceConfig(out=str(tmp_path), seeds=1, algos=["sac"], plays=1, eval_episodes=1, random_episodes=1,
                          jobs=1, env_id="deepbuilder/BlockStackingLocal-v0", env_kwargs=kwargs, best_constant=True,
                          backend="sbx", sac_actor_relative=[[144, 0], [145, 1]])
    state_baselines(cfg)
    found = json.loads((tmp_path / "best_constant_relative" / "action.json").read_text())
    assert found["pairs"] == [[144, 0], [145, 1]] and len(found["action"]) == 6
    rows = read_evals(tmp_path / "best_constant_relative" / "evals.csv")[0]
    assert [r["seed"] for r in rows] == [EVAL_SEED]
    report = write_report(cfg)
    assert report["best_constant_relative"]["episodes"] == 1 and report["best_constant"] is not None
