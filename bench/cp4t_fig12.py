"""Fig. 12's figures of ``cp4t`` (CP-4 of the SDF truncated at 3 voxels, issue 34) beside ``cp4`` (of the whole SDF)
and the shipped ``cae144`` on the same unseen states (``deepbuilder cae eval``'s protocol:
:func:`simulation.state.compare.compare` on a data folder's validation split).

The truncated rows' MSE is of the SDF clamped as they reconstruct it (as ``cae eval`` measures a truncated CAE); so
that the MSE compares, the same is given for ``cp4`` with its reconstruction and the target both clamped at cp4t's
truncation (``mse_clamped``). The near-surface error and the IoU are the same measure for all rows (the clamp lies
beyond the 2-voxel near band). Writes ``fig12.md`` and ``fig12.json`` into ``--out``.

    .venv/bin/python bench/cp4t_fig12.py --data /work/cae34/data --count 200 --out bench/results/cp4t
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # a worker's threads (services.process)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from simulation.state.compare import compare, format_by_segments, format_table
from simulation.state.data import CAEDataset
from simulation.state.encoders import make_encoder
from simulation.state.train_cae import reconstruction_metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True)
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--out", required=True)
    ap.add_argument("--methods", default="cp4,cp4t,cae144")
    args = ap.parse_args()
    methods = args.methods.split(",")
    weights = {"cae144": str(Path(__file__).resolve().parents[1] / "simulation/state/weights/cae144.pt")}
    res = compare(args.data, weights=weights, count=args.count, methods=methods, progress=False)
    # cp4 against the clamped SDF, clamped as cp4t's reconstruction is: an MSE that compares with cp4t's
    ds = CAEDataset(args.data, "val", noise_std=0.0)
    spacing = float(ds.grid().spacing.max())
    cp4, cp4t = make_encoder("cp4", ds.grid_shape), make_encoder("cp4t", ds.grid_shape, grid_bounds=ds.grid_bounds)
    t = cp4t.truncation
    assert t is not None
    clamped = []
    for i in range(res["states"]):
        sdf = ds.clean(i)
        r = np.clip(cp4.decode(cp4.encode(sdf)), -t, t)
        clamped.append(reconstruction_metrics(np.clip(sdf, -t, t), r, spacing)["mse"])
    for row in res["rows"]:
        if row["method"] == "cp4":
            row["mse_clamped"] = float(np.mean(clamped))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    text = (format_table(res) + f"\n\ncp4's MSE with its reconstruction and the target clamped to +-{t * 1e3:.1f} mm "
            f"(cp4t's truncation): {np.mean(clamped):.3g}\n\nPer printed segment count (MSE m^2 / solid IoU):\n\n"
            + format_by_segments(res) + "\n")
    (out / "fig12.md").write_text(text)
    (out / "fig12.json").write_text(json.dumps({k: v for k, v in res.items() if k != "recon"}, indent=1))
    print(text)


if __name__ == "__main__":
    main()
