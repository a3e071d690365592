"""Learning curves as a PNG: return, tallest stack and collisions per play, runs side by side.

Like the paper's Fig. 4 (TD3) and Fig. 5 (SAC): one column per run (e.g. SAC | TD3), one row per
measure, the raw per-play values faint and a rolling mean on top; random pre-collection plays shaded.
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from agent.envs import scene_api

MEASURES = (
    ("return", "return per play"),
    ("max_stack_blocks", "tallest stack per play [blocks]"),
    ("collisions", "collisions per play"),
)


def read_plays(path: str | Path) -> dict[str, np.ndarray]:
    """``plays.csv`` (of a run folder or the file itself) as columns."""
    path = Path(path)
    if path.is_dir():
        path = path / "plays.csv"
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"expected at least one play in {path}, found none")
    cols: dict[str, np.ndarray] = {}
    for key in ("play", "return", "max_tower_height", "collisions"):
        cols[key] = np.array([float(r[key]) for r in rows])
    cols["random"] = np.array([r.get("phase") == "random" for r in rows])
    if rows[0].get("max_stack_blocks") not in (None, ""):
        cols["max_stack_blocks"] = np.array([float(r["max_stack_blocks"]) for r in rows])
    else:  # a run logged before the stack measure: its height in 8 cm layers
        cols["max_stack_blocks"] = np.array([scene_api.tower_blocks(h) for h in cols["max_tower_height"]], float)
    return cols


def rolling_mean(x: np.ndarray, window: int) -> np.ndarray:
    window = max(1, min(window, len(x)))
    c = np.cumsum(np.insert(x, 0, 0.0))
    out = np.empty_like(x, dtype=float)
    for i in range(len(x)):
        lo = max(0, i + 1 - window)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def plot_runs(runs: Mapping[str, str | Path], out: str | Path, window: int = 50) -> Path:
    """One column per ``label -> run folder or plays.csv``; writes ``out`` (PNG) and returns its path."""
    if not runs:
        raise ValueError("expected at least one run to plot, got none")
    data = {label: read_plays(p) for label, p in runs.items()}
    fig, axes = plt.subplots(
        len(MEASURES), len(data), figsize=(5 * len(data), 7.5), sharex="col", sharey="row", squeeze=False
    )
    for col, (label, cols) in enumerate(data.items()):
        x = np.arange(1, len(cols["play"]) + 1)
        for row, (key, title) in enumerate(MEASURES):
            ax = axes[row][col]
            y = cols[key]
            ax.plot(x, y, color="0.75", linewidth=0.6)
            ax.plot(x, rolling_mean(y, window), color="C0" if col == 0 else "C1", linewidth=1.6)
            if cols["random"].any():
                ax.axvspan(1, int(np.flatnonzero(cols["random"]).max()) + 1, color="0.92", zorder=0)
            ax.set_ylabel(title)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(label)
        axes[-1][col].set_xlabel("play")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
