"""Deliberate prints? A case B policy's held-out episodes split by what the constant middle action does on them.

Without permission to seed a segment must stand on an initial block (or on what was printed on one). The constant
middle action of a ``deepbuilder reproduce case-b`` folder (``constant/evals.csv``) prints only where a block
happens to stand at the field's centre; a policy that prints where the blocks are also prints on the episodes where
that action prints nothing. For every run of ``ALGO``, this reads the evaluation episodes of the model ``best.json``
names (a plan with ``--select-episodes``; ``--final``: the last evaluation) and prints the mean segments printed on
the held-out seeds where the constant action printed nothing and on the others, beside the random policy's. Reads
the plan's CSV files only; runs no env.

    .venv/bin/python bench/case_b_deliberate.py runs/case-b-noseed --algo td3 [--final]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from agent.reproduce_report import read_evals


def episodes(path: Path, play: int | None = None) -> dict[int, float]:
    """``seed -> segments printed`` of an evals.csv at ``play`` (None: its only or last play)."""
    plays = read_evals(path)
    return {int(r["seed"]): r["final_segments"] for r in plays[max(plays) if play is None else play]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", type=Path, help="a deepbuilder reproduce case-b folder")
    ap.add_argument("--algo", default="td3")
    ap.add_argument("--final", action="store_true", help="the last evaluation, not the model best.json names")
    args = ap.parse_args()
    print(f"command: .venv/bin/python bench/case_b_deliberate.py {args.folder} --algo {args.algo}"
          + (" --final" if args.final else ""))
    constant = episodes(args.folder / "constant" / "evals.csv")
    empty = {s for s, v in constant.items() if v == 0}
    print(f"constant middle action: {np.mean(list(constant.values())):.2f} segments per play; nothing printed on "
          f"{len(empty)} of {len(constant)} held-out seeds {sorted(empty)}")
    rnd = episodes(args.folder / "random" / "evals.csv")
    print(f"random policy: {np.mean(list(rnd.values())):.2f} over {len(rnd)} seeds; on those seeds "
          f"{np.mean([v for s, v in rnd.items() if s in empty] or [np.nan]):.2f}")
    on_empty: list[float] = []
    on_other: list[float] = []
    for run in sorted(args.folder.glob(f"{args.algo}_s*")):
        evals = run / "evals.csv"
        if not evals.exists():
            continue
        play = None if args.final else json.loads((run / "best.json").read_text())["play"]
        eps = episodes(evals, play)
        e = [v for s, v in eps.items() if s in empty]
        o = [v for s, v in eps.items() if s in constant and s not in empty]
        on_empty += e
        on_other += o
        shown = "last" if play is None else f"play {play}"
        print(f"{run.name} ({shown}): {np.mean(e):.2f} segments where the constant action printed nothing "
              f"{[int(v) for v in e]}, {np.mean(o):.2f} on the other seeds")
    if on_empty:
        print(f"all runs: {np.mean(on_empty):.2f} segments per play where the constant action printed nothing "
              f"({sum(v > 0 for v in on_empty)} of {len(on_empty)} plays print), {np.mean(on_other):.2f} on the others")


if __name__ == "__main__":
    main()
