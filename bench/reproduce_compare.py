"""Learning runs side by side on the same seeds: `deepbuilder reproduce case-a|case-b` folders compared at one play.

For each folder (``NAME=PATH``, one case for all) and algorithm, the evaluation score of every seed that reached
``--at`` plays (the mean over its deterministic held-out episodes of the case's score: case A the final stack,
case B the segments printed), then the median and IQM over the seeds the folders share, with 95 %
percentile-bootstrap intervals (:func:`agent.reproduce_report.interval`), collisions and return (the folder's own
reward) per evaluation play, and the folder's random and constant-action baselines (a return above a baseline's with a
lower score says the reward's optimum is not the score). Only seeds present in every folder at that play count,
so that two settings are compared on the same seeds. With two folders, the paired difference per seed.

``--plot PNG`` draws the folders' evaluation curves, one panel per algorithm, one line per folder (the median over
its seeds, the interquartile range shaded) and its random baseline dashed: case B's two plans with and without
permission to seed give the paper's Fig. 14. A folder without runs of an algorithm sits out that algorithm's rows
and panel.

``NAME=PATH@ALGO`` picks one algorithm of a folder, so that runs of two algorithms (or of one algorithm in two
plans) are compared as settings on the same seeds: every entry then names its algorithm, the table has one group
(paired with two entries) and the plot one panel.

    .venv/bin/python bench/reproduce_compare.py paper=runs/case-a-sbx structure=runs/case-a-structure --at 1000
    .venv/bin/python bench/reproduce_compare.py seed=runs/case-b noseed=runs/case-b-noseed --at 500 --plot fig14.png
    .venv/bin/python bench/reproduce_compare.py sac=runs/case-b@sac td3=runs/case-b-td3@td3 --at 200
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.cases import Case, case_of
from agent.reproduce_report import draw_band, interval, read_evals, score_curve


def case_of_plan(folder: Path) -> Case:
    """The case of a reproduce folder, from its plan (``reproduce.json``: the env id)."""
    plan = folder / "reproduce.json"
    if not plan.exists():
        raise SystemExit(f"expected a deepbuilder reproduce folder (with reproduce.json), got {folder}")
    return case_of(json.loads(plan.read_text()).get("env_id", "deepbuilder/BlockStackingLocal-v0"))


def run_seeds(folder: Path, algo: str) -> dict[int, Path]:
    """``seed -> run folder`` of the runs ``<algo>_s<seed>`` in ``folder``."""
    out = {}
    for run in sorted(folder.glob(f"{algo}_s*")):
        m = re.fullmatch(rf"{algo}_s(\d+)", run.name)
        if m:
            out[int(m.group(1))] = run
    return out


def scores_at(folder: Path, algo: str, play: int, case: Case) -> dict[int, tuple[float, float, float]]:
    """``seed -> (mean score, mean collisions, mean return)`` of the runs ``<algo>_s<seed>`` in ``folder`` at
    ``play``."""
    out = {}
    for seed, run in run_seeds(folder, algo).items():
        episodes = read_evals(run / "evals.csv").get(play)
        if episodes:
            out[seed] = (float(np.mean([e[case.score] for e in episodes])),
                         float(np.mean([e["collisions"] for e in episodes])),
                         float(np.mean([e["return"] for e in episodes])))
    return out


def baseline(folder: Path, name: str, case: Case) -> str:
    episodes = read_evals(folder / name / "evals.csv").get(0)
    if not episodes:
        return "-"
    return (f"{np.mean([e[case.score] for e in episodes]):.2f} "
            f"({np.mean([e['collisions'] for e in episodes]):.1f} coll., return "
            f"{np.mean([e['return'] for e in episodes]):.2f}, {len(episodes)} ep.)")


def paired(per: dict[str, dict[int, tuple[float, float, float]]], names: list[str], shared: list[int],
           algo: str) -> str:
    """The paired difference of two settings on their shared seeds (second minus first, the score): per seed, the
    mean with a 95 % bootstrap interval, and the two-sided p of an exact sign-flip permutation test (all 2^n sign
    patterns of the differences; n <= 16)."""
    a, b = names
    d = np.array([per[b][k][0] - per[a][k][0] for k in shared])
    if len(d) < 2 or len(d) > 16:
        return ""
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * len(d))).reshape(len(d), -1).T
    p = float(np.mean(np.abs(signs @ d) >= abs(d.sum()) - 1e-12))
    if np.all(d == d[0]):
        lo = hi = float(d[0])
    else:
        from scipy import stats

        ci = stats.bootstrap((d,), np.mean, n_resamples=10_000, confidence_level=0.95, method="percentile",
                             rng=np.random.default_rng(0)).confidence_interval
        lo, hi = float(ci.low), float(ci.high)
    per_seed = ", ".join(f"s{k}: {x:+.2f}" for k, x in zip(shared, d, strict=True))
    return (f"| {b} - {a} | {algo.upper()} | {len(d)} | {per_seed} | mean {d.mean():+.2f} [{lo:+.2f}, {hi:+.2f}] | "
            f"{b} higher on {int(np.sum(d > 0))} of {len(d)} seeds | sign-flip p = {p:.3f} | |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", nargs="+", help="NAME=PATH of a reproduce folder")
    ap.add_argument("--at", type=int, required=True, help="the play to compare at (an evaluation point)")
    ap.add_argument("--algos", nargs="+", default=["sac", "td3"])
    ap.add_argument("--plot", default=None, help="a PNG of the evaluation curves (one panel per algorithm)")
    args = ap.parse_args()
    folders: dict[str, Path] = {}
    picked: dict[str, str] = {}
    for item in args.runs:
        name, sep, path = item.partition("=")
        path, at, algo = path.partition("@")
        if not sep or not Path(path).is_dir() or (at and not algo):
            raise SystemExit(f"expected NAME=PATH or NAME=PATH@ALGO of a folder, got {item!r}")
        folders[name] = Path(path)
        if algo:
            picked[name] = algo
    if picked and len(picked) != len(folders):
        raise SystemExit(f"expected every entry with @ALGO or none, got it on {sorted(picked)} of {list(folders)}")
    found = {name: case_of_plan(folder) for name, folder in folders.items()}
    case = next(iter(found.values()))
    if any(c is not case for c in found.values()):
        cases = ", ".join(f"{n}: case {c.name}" for n, c in found.items())
        raise SystemExit(f"expected folders of one case, got {cases}")
    word = case.score_name
    print(f"## case {case.name.upper()} at play {args.at}: {word} per seed, median / IQM over the shared seeds "
          "[95 % CI]\n")
    print(f"| setting | algo | shared seeds | per seed ({word} / collisions / return) | median [CI] | IQM [CI] | "
          "random | constant |")
    print("|---|---|---|---|---|---|---|---|")
    groups = groups_of(folders, picked, args.algos)
    for label, members in groups.items():
        per = {name: scores_at(folders[name], algo, args.at, case) for name, algo in members.items()}
        shared = sorted(set.intersection(*(set(p) for p in per.values())))
        if not shared:
            print(f"| ({label}: no seed at play {args.at} in every folder) | | | | | | | |")
            continue
        for name, algo in members.items():
            s = np.array([per[name][k][0] for k in shared])
            med, iqm = interval(s, "median"), interval(s, "iqm")
            seeds = ", ".join(f"s{k}: {per[name][k][0]:.2f} / {per[name][k][1]:.1f} / {per[name][k][2]:.2f}"
                              for k in shared)
            folder = folders[name]
            print(f"| {name} | {algo.upper()} | {len(shared)} | {seeds} | {med[0]:.2f} [{med[1]:.2f}, {med[2]:.2f}] | "
                  f"{iqm[0]:.2f} [{iqm[1]:.2f}, {iqm[2]:.2f}] | {baseline(folder, 'random', case)} | "
                  f"{baseline(folder, 'constant', case)} |")
        if len(members) == 2:
            print(paired(per, list(members), shared, label))
    if args.plot:
        print(f"\nwritten: {plot(folders, groups, case, Path(args.plot))}")
    print(f"\ncommand: .venv/bin/python bench/reproduce_compare.py {' '.join(args.runs)} --at {args.at}"
          + (f" --algos {' '.join(args.algos)}" if args.algos != ["sac", "td3"] and not picked else "")
          + (f" --plot {args.plot}" if args.plot else ""))


def groups_of(folders: dict[str, Path], picked: dict[str, str], algos: list[str]) -> dict[str, dict[str, str]]:
    """``label -> {name: algo}``: one group per algorithm of the folders that hold its runs, or, with ``@ALGO``
    entries (``picked``), one group of every entry with its own algorithm."""
    if picked:
        return {"settings": dict(picked)}
    groups = {algo: {name: algo for name, folder in folders.items() if run_seeds(folder, algo)} for algo in algos}
    out = {algo: members for algo, members in groups.items() if members}
    if not out:
        raise SystemExit(f"expected runs of {algos} (<algo>_s<seed> folders) in {[str(f) for f in folders.values()]}, "
                         "got none")
    return out


def plot(folders: dict[str, Path], groups: dict[str, dict[str, str]], case: Case, path: Path) -> Path:
    """One panel per group (:func:`groups_of`), one line per member; the colour of a folder is the same in all."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(groups), figsize=(5 * len(groups), 3.8), sharey=True, squeeze=False)
    colours = {name: f"C{k}" for k, name in enumerate(folders)}
    for ax, (label, members) in zip(axes[0], groups.items(), strict=True):
        for name, algo in members.items():
            folder, colour = folders[name], colours[name]
            curves = {seed: score_curve(read_evals(run / "evals.csv"), case)
                      for seed, run in run_seeds(folder, algo).items()}
            seeds = sum(1 for c in curves.values() if c)
            draw_band(ax, curves, f"{name} ({seeds} seeds with data)", colour=colour)
            rnd = read_evals(folder / "random" / "evals.csv").get(0)
            if rnd:
                ax.axhline(float(np.mean([e[case.score] for e in rnd])), color=colour, ls="--", lw=1,
                           label=f"{name}: random policy")
        ax.set_title(label.upper() if label != "settings" else "")
        ax.legend(loc="upper left", fontsize=8)
        ax.set_xlabel("training plays (after the random plays)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"{case.score_title}, eval")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


if __name__ == "__main__":
    main()
