"""Issue 31's comparison: what case B's learners build under the FE reward beside the print-gated one, on the same
training seeds and held-out evaluation seeds (two ``deepbuilder reproduce case-b`` folders that differ only in
``--reward``).

Per arm, at ``--play``: the per-seed mean over its evaluation episodes of the tallest connected structure in the
field (height, segments), the covered-area gain, the FE measures of the final structure (largest displacement,
utilisation: the largest von Mises stress over the material's strength) and the share of plays whose structure
holds (utilisation < 1); then the median over seeds with a 95 % bootstrap interval. A structure that does not
hold counts with height 0 in "height that holds" (a taller structure that fails under its own weight is not
taller). The target: the FE arm's structures hold (utilisation < 1) at no more than 10 % less height than the
gated arm's.

    .venv/bin/python bench/fe_reward_compare.py FE_DIR GATED_DIR [--play 200] [--algo sac]
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.reproduce_report import interval

COLUMNS = (
    ("tallest_height_m", "tallest structure in the field (cm)", 100.0),
    ("held_height_m", "height that holds (cm)", 100.0),
    ("tallest_segments", "its segments", 1.0),
    ("final_segments", "segments printed", 1.0),
    ("covered_area_gain_m2", "covered-area gain (cm^2)", 1e4),
    ("fe_max_displacement_m", "largest displacement (mm)", 1e3),
    ("fe_utilisation", "utilisation", 1.0),
    ("holds", "plays that hold", 1.0),
)


def _float(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else math.nan
    except ValueError:
        return math.nan


def seed_means(run: Path, algo: str, play: int) -> dict[int, dict[str, float]]:
    """Per training seed, the mean of each column over its evaluation episodes at ``play``."""
    out: dict[int, dict[str, float]] = {}
    for folder in sorted(run.glob(f"{algo}_s*")):
        path = folder / "evals.csv"
        if not path.exists():
            continue
        rows = [r for r in csv.DictReader(path.open()) if r.get("play") == str(play)]
        if not rows:
            continue
        for r in rows:
            util = _float(r.get("fe_utilisation"))
            r["holds"] = str(float(math.isfinite(util) and util < 1.0))
            r["held_height_m"] = str(_float(r.get("tallest_height_m")) if r["holds"] == "1.0" else 0.0)
        out[int(folder.name.rsplit("_s", 1)[1])] = {
            key: float(np.nanmean([_float(r.get(key)) for r in rows])) for key, _, _ in COLUMNS}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("fe", type=Path)
    ap.add_argument("gated", type=Path)
    ap.add_argument("--play", type=int, default=200)
    ap.add_argument("--algo", default="sac")
    args = ap.parse_args()
    arms = {"fe": seed_means(args.fe, args.algo, args.play), "print-gated": seed_means(args.gated, args.algo,
                                                                                         args.play)}
    seeds = sorted(set(arms["fe"]) & set(arms["print-gated"]))
    print(f"## FE reward vs print-gated, {args.algo} at play {args.play}, seeds {seeds}: median over seeds [95 % "
          f"bootstrap] (per seed)\n")
    print("| measure | " + " | ".join(arms) + " |")
    print("|---|" + "---|" * len(arms))
    for key, label, scale in COLUMNS:
        cells = []
        for arm in arms.values():
            x = np.array([arm[s][key] * scale for s in seeds])
            point, lo, hi = interval(x, "median")
            cells.append(f"{point:.3g} [{lo:.3g}, {hi:.3g}] ({', '.join(f'{v:.3g}' for v in x)})")
        print(f"| {label} | " + " | ".join(cells) + " |")
    if seeds:
        fe = np.median([arms["fe"][s]["held_height_m"] for s in seeds])
        gated = np.median([arms["print-gated"][s]["held_height_m"] for s in seeds])
        print(f"\nheight that holds, fe / gated: {fe / gated:.3f} (target >= 0.90)" if gated > 0 else "")
    print(f"\ncommand: .venv/bin/python bench/fe_reward_compare.py {args.fe} {args.gated} --play {args.play} "
          f"--algo {args.algo}")


if __name__ == "__main__":
    main()
