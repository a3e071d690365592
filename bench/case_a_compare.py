"""Case A learning runs side by side on the same seeds: `deepbuilder reproduce case-a` folders compared at one play.

For each folder (``NAME=PATH``) and algorithm, the evaluation stack of every seed that reached ``--at`` plays (the
mean final stack over its deterministic held-out episodes), then the median and IQM over the seeds the folders
share, with 95 % percentile-bootstrap intervals (:func:`agent.reproduce.interval`), collisions and return (the
folder's own reward) per evaluation play, and the folder's random and constant-action baselines (a return above a
baseline's with a lower stack says the reward's optimum is not the stack). Only seeds present in every folder at
that play count, so that two settings are compared on the same seeds.

    .venv/bin/python bench/case_a_compare.py paper=runs/case-a-sbx structure=runs/case-a-structure --at 1000
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.reproduce import interval, read_evals


def scores_at(folder: Path, algo: str, play: int) -> dict[int, tuple[float, float, float]]:
    """``seed -> (mean final stack, mean collisions, mean return)`` of the runs ``<algo>_s<seed>`` in ``folder`` at
    ``play``."""
    out = {}
    for run in sorted(folder.glob(f"{algo}_s*")):
        m = re.fullmatch(rf"{algo}_s(\d+)", run.name)
        episodes = read_evals(run / "evals.csv").get(play) if m else None
        if m and episodes:
            out[int(m.group(1))] = (float(np.mean([e["final_stack_blocks"] for e in episodes])),
                                    float(np.mean([e["collisions"] for e in episodes])),
                                    float(np.mean([e["return"] for e in episodes])))
    return out


def baseline(folder: Path, name: str) -> str:
    episodes = read_evals(folder / name / "evals.csv").get(0)
    if not episodes:
        return "-"
    return (f"{np.mean([e['final_stack_blocks'] for e in episodes]):.2f} "
            f"({np.mean([e['collisions'] for e in episodes]):.1f} coll., return "
            f"{np.mean([e['return'] for e in episodes]):.2f}, {len(episodes)} ep.)")


def paired(per: dict[str, dict[int, tuple[float, float, float]]], names: list[str], shared: list[int],
           algo: str) -> str:
    """The paired difference of two settings on their shared seeds (second minus first, final stack): per seed, the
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
    ap.add_argument("runs", nargs="+", help="NAME=PATH of a reproduce case-a folder")
    ap.add_argument("--at", type=int, required=True, help="the play to compare at (an evaluation point)")
    ap.add_argument("--algos", nargs="+", default=["sac", "td3"])
    args = ap.parse_args()
    folders = {}
    for item in args.runs:
        name, sep, path = item.partition("=")
        if not sep or not Path(path).is_dir():
            raise SystemExit(f"expected NAME=PATH of a folder, got {item!r}")
        folders[name] = Path(path)
    print(f"## case A at play {args.at}: final stack per seed, median / IQM over the shared seeds [95 % CI]\n")
    print("| setting | algo | shared seeds | per seed (stack / collisions / return) | median [CI] | IQM [CI] | "
          "random | constant |")
    print("|---|---|---|---|---|---|---|---|")
    for algo in args.algos:
        per = {name: scores_at(folder, algo, args.at) for name, folder in folders.items()}
        shared = sorted(set.intersection(*(set(p) for p in per.values())))
        if not shared:
            continue
        for name, folder in folders.items():
            s = np.array([per[name][k][0] for k in shared])
            med, iqm = interval(s, "median"), interval(s, "iqm")
            seeds = ", ".join(f"s{k}: {per[name][k][0]:.2f} / {per[name][k][1]:.1f} / {per[name][k][2]:.2f}"
                              for k in shared)
            print(f"| {name} | {algo.upper()} | {len(shared)} | {seeds} | {med[0]:.2f} [{med[1]:.2f}, {med[2]:.2f}] | "
                  f"{iqm[0]:.2f} [{iqm[1]:.2f}, {iqm[2]:.2f}] | {baseline(folder, 'random')} | "
                  f"{baseline(folder, 'constant')} |")
        if len(folders) == 2:
            print(paired(per, list(folders), shared, algo))
    print(f"\ncommand: .venv/bin/python bench/case_a_compare.py {' '.join(args.runs)} --at {args.at}"
          + (f" --algos {' '.join(args.algos)}" if args.algos != ["sac", "td3"] else ""))


if __name__ == "__main__":
    main()
