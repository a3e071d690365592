"""Issue 30's learner plans side by side: per ``deepbuilder reproduce case-b`` folder (``LABEL=DIR``), the final
models' and the validation-selected models' segments on the initial blocks (median over training seeds with a
95 % bootstrap interval, per seed), the sampled training plays' segments on the blocks in blocks of 25 plays
(rising then falling is the unlearning), and the plan's own baselines on the same held-out seeds (random, the
middle and the CEM-searched best constant, the oracle), all from the plan's ``report.json`` and ``plays.csv``.

    .venv/bin/python bench/sense_learners.py LABEL=RUN_DIR [LABEL=RUN_DIR ...] [--algo sac]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.reproduce_report import interval

KEY = "segments_on_blocks"


def _cell(values: list[float]) -> str:
    if not values:
        return "-"
    point, lo, hi = interval(np.asarray(values, dtype=float), "median")
    return f"{point:.1f} [{lo:.1f}, {hi:.1f}] ({', '.join(f'{v:.1f}' for v in values)})"


def training_blocks(run: Path, algo: str, size: int = 25) -> list[float]:
    """The mean over seeds of the training plays' segments on the blocks, per block of ``size`` plays."""
    per_seed = []
    for path in sorted(run.glob(f"{algo}_s*/plays.csv")):
        values = [float(r[KEY]) for r in csv.DictReader(path.open()) if r.get("phase", "train") == "train"]
        per_seed.append([float(np.mean(values[k:k + size])) for k in range(0, len(values), size)])
    if not per_seed:
        return []
    n = min(len(s) for s in per_seed)
    return [float(np.mean([s[k] for s in per_seed])) for k in range(n)]


def row(label: str, run: Path, algo: str) -> dict[str, str]:
    report = json.loads((run / "report.json").read_text())
    algos = report["algos"].get(algo, {})
    final = [float(v[KEY]) for _, v in sorted(algos.get("per_seed", {}).items())]
    selected = [float(v[KEY]) for _, v in sorted(algos.get("selected", {}).get("per_seed", {}).items())]
    base = {name: report.get(name) for name in ("random", "constant", "best_constant", "oracle")}
    kw = report["config"]["env_kwargs"]
    return {
        "plan": label, "aim": kw.get("aim", "field"), "observe": kw.get("observe", "encoded"),
        "lr": str(report["config"].get("learning_rate") or "3e-4"),
        "final": _cell(final), "selected": _cell(selected),
        "training": " / ".join(f"{v:.1f}" for v in training_blocks(run, algo)),
        "baselines": " / ".join("-" if b is None else f"{float(b.get(KEY, b.get('score', 0.0))):.1f}"
                                for b in base.values()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("runs", nargs="+", metavar="LABEL=RUN_DIR")
    ap.add_argument("--algo", default="sac")
    args = ap.parse_args()
    print(f"## {args.algo}: segments on the initial blocks per held-out play (no seeding)\n")
    print("| plan | aim | observe | lr | final models, median [95 % CI] (per seed) | best on validation seeds | "
          "training plays, per 25 | random / middle / best constant / oracle |")
    print("|---|---|---|---|---|---|---|---|")
    for spec in args.runs:
        label, _, folder = spec.partition("=")
        r = row(label, Path(folder), args.algo)
        print("| " + " | ".join(r.values()) + " |")
    print(f"\ncommand: .venv/bin/python bench/sense_learners.py {' '.join(args.runs)} --algo {args.algo}")


if __name__ == "__main__":
    main()
