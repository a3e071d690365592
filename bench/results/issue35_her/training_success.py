"""Training plays' brief success per 100 plays (sampled actions, the training briefs), mean over the runs of an arm.
A play met its brief when its sparse return is above -actions (its last step paid 0).
Run: python bench/results/issue35_her/training_success.py /work/runs/gf_pilot"""
import csv
import sys
from pathlib import Path

root = Path(sys.argv[1])
arms = {"HER + goal features": "her_s", "SAC + goal features": "sac_s", "HER, plain networks": "plainher_s"}
for label, prefix in arms.items():
    runs = sorted(root.glob(f"{prefix}[0-9]"))
    blocks: dict[int, list[float]] = {}
    for run in runs:
        with open(run / "plays.csv") as f:
            rows = [r for r in csv.DictReader(f) if r.get("phase", "train") == "train"]
        for i in range(0, len(rows), 100):
            b = rows[i:i + 100]
            if len(b) == 100:
                blocks.setdefault(i + 100, []).append(sum(float(r["return"]) > -float(r["actions"]) + 0.5
                                                          for r in b) / 100)
    print(f"{label} ({len(runs)} runs): " + ", ".join(f"{p}: {sum(v) / len(v):.2f}" for p, v in sorted(blocks.items())
                                                      if len(v) == len(runs)))
