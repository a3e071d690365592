"""The report of a ``deepbuilder reproduce`` folder (:mod:`agent.reproduce` runs the plan that fills it), read back.

What the report reads of the folder: ``<algo>_s<k>/evals.csv`` (:func:`read_evals`, the held-out evaluations) and
``select.csv`` (the validation seeds', checkpoint selection), ``plays.csv`` (training collisions) and the baselines'
``<name>/evals.csv`` (:data:`BASELINES`). What it writes beside them:

    report.json, report.md     per algorithm: median and IQM of the score over seeds with 95 % bootstrap
                               intervals (:func:`interval`, scipy.stats.bootstrap), the distribution of scores,
                               collisions per play; the baselines beside them
    curves.png                 the evaluation score against plays, one panel per algorithm (like the paper's
                               Figs. 4/5 and 14), median over seeds with the interquartile range shaded
                               (:func:`draw_band`)

The score of one seed is the mean over its evaluation episodes of the case's measure (``Case.score``): case A the
final stack (blocks in the tallest connected stack on the play field, the scene's stack measure), case B the segments
printed (the structure's segment count at the end of the play, the initial blocks not counted). ``report.json`` keeps
the mean of every evaluation column per seed beside the score. With ``select_episodes`` the report adds a second row
per algorithm: the held-out score of each run's model that did best on the validation seeds (checkpoint selection, as
SB3's EvalCallback keeps a best model, but chosen on other seeds than it is scored on, so that the choice does not
flatter the score).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np

from agent.cases import Case
from services.credentials import without_secrets

#: the first validation seed of checkpoint selection (``select_episodes``): neither training's nor evaluation's
SELECT_SEED = 200_000
#: the baselines beside the runs (their folders) and their labels in the report
BASELINES = {"random": "random", "constant": "constant middle action",
             "best_constant": "best constant action (searched on training seeds)",
             "best_constant_relative": "best constant in the relative actor's frame (searched on training seeds)",
             "oracle": "scripted oracle (reads the true state)"}


class Plan(Protocol):
    """What the report reads of a plan: :class:`agent.reproduce.ReproduceConfig` (a dataclass), which is not
    imported here because the plan's module imports this one."""

    __dataclass_fields__: ClassVar[dict[str, Any]]
    out: str
    algos: list[str]
    plays: int
    select_episodes: int

    @property
    def seed_list(self) -> list[int]: ...

    @property
    def case(self) -> Case: ...


# ---------------------------------------------------------------------------------------------- the folder
def run_dir(cfg: Plan, algo: str, seed: int) -> Path:
    return Path(cfg.out) / f"{algo}_s{seed}"


def read_evals(path: Path) -> dict[int, list[dict[str, float]]]:
    """``evals.csv`` as ``play -> episode rows`` (numbers as floats); empty when the file is missing."""
    out: dict[int, list[dict[str, float]]] = {}
    if not path.exists():
        return out
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            out.setdefault(int(row["play"]), []).append({k: float(v) for k, v in row.items()})
    return out


def selected_play(curve: dict[int, float]) -> int | None:
    """The play whose score in ``curve`` (``play -> score``) is highest, the earliest of a tie; None when empty."""
    return max(sorted(curve), key=lambda p: curve[p]) if curve else None


# ---------------------------------------------------------------------------------------------- the report
def interval(scores: np.ndarray, stat: str, seed: int = 0) -> tuple[float, float, float]:
    """Point estimate and 95 % percentile-bootstrap interval of the median or the IQM of ``scores : (n,)``."""
    from scipy import stats

    def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.asarray(stats.trim_mean(x, 0.25, axis=axis))

    def median(x: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.asarray(np.median(x, axis=axis))

    if stat not in ("median", "iqm"):
        raise ValueError(f"expected stat 'median' or 'iqm', got {stat!r}")
    fn = median if stat == "median" else iqm
    point = float(fn(scores, axis=-1))
    if len(scores) < 2 or np.all(scores == scores[0]):
        return point, point, point
    res = stats.bootstrap((scores,), fn, n_resamples=10_000, confidence_level=0.95, method="percentile",
                          rng=np.random.default_rng(seed))
    return point, float(res.confidence_interval.low), float(res.confidence_interval.high)


def score_curve(evals: dict[int, list[dict[str, float]]], case: Case) -> dict[int, float]:
    """``play -> score`` (the mean over that play's evaluation episodes) of one run's ``read_evals``."""
    return {play: _summarise(eps, case)["score"] for play, eps in sorted(evals.items())}


def _summarise(episodes: list[dict[str, float]], case: Case) -> dict[str, float]:
    """The mean of every evaluation column over ``episodes``, with the case's score as ``score`` and the collisions
    as ``collisions_per_play``."""
    means = {k: float(np.mean([e[k] for e in episodes])) for k in case.eval_columns if k in episodes[0]}
    return {"score": means[case.score], **means, "collisions_per_play": means["collisions"]}


def write_report(cfg: Plan) -> dict[str, Any]:
    out, case = Path(cfg.out), cfg.case
    report: dict[str, Any] = {"config": without_secrets(asdict(cfg)), "case": case.name, "score": case.score,
                              "algos": {}, "random": None, "constant": None, "best_constant": None,
                              "best_constant_relative": None, "oracle": None}
    for name in BASELINES:
        rows = read_evals(out / name / "evals.csv").get(0)
        if rows:
            report[name] = {**_summarise(rows, case), "episodes": len(rows),
                            "score_counts": _counts([e[case.score] for e in rows])}
    for algo in cfg.algos:
        per_seed, curves, finals, train_coll = {}, {}, [], []
        for seed in cfg.seed_list:
            evals = read_evals(run_dir(cfg, algo, seed) / "evals.csv")
            curves[seed] = score_curve(evals, case)
            if cfg.plays in evals:
                per_seed[seed] = _summarise(evals[cfg.plays], case)
                finals += [e[case.score] for e in evals[cfg.plays]]
            train_coll.append(_train_collisions(run_dir(cfg, algo, seed) / "plays.csv"))
        entry: dict[str, Any] = {"seeds_done": sorted(per_seed), "per_seed": per_seed, "curves": curves}
        if per_seed:
            entry.update(_aggregate(per_seed, finals))
            entry["train_collisions_last_250"] = float(np.nanmean(train_coll)) if train_coll else math.nan
        if cfg.select_episodes > 0:
            entry["selected"] = _selected(cfg, algo, sorted(per_seed))
        report["algos"][algo] = entry
    (out / "report.json").write_text(json.dumps(report, indent=2, default=float))
    (out / "report.md").write_text(report_markdown(report))
    plot_curves(report, out / "curves.png")
    return report


def _aggregate(per_seed: dict[int, dict[str, float]], episodes: list[float]) -> dict[str, Any]:
    """Median and IQM with intervals over the seeds' ``score``, the episodes' score counts, mean collisions and
    return."""
    scores = np.array([v["score"] for v in per_seed.values()])
    return {"median": interval(scores, "median"), "iqm": interval(scores, "iqm"), "score_counts": _counts(episodes),
            "collisions_per_play": float(np.mean([v["collisions_per_play"] for v in per_seed.values()])),
            "return_per_play": float(np.mean([v["return"] for v in per_seed.values()]))}


def _selected(cfg: Plan, algo: str, seeds: list[int]) -> dict[str, Any]:
    """Checkpoint selection over the finished runs ``seeds``: per seed the play whose model scored best on the
    validation seeds, and that model's held-out evaluation (the same columns as the final one's)."""
    case = cfg.case
    per_seed: dict[int, dict[str, float]] = {}
    episodes: list[float] = []
    for seed in seeds:
        rd = run_dir(cfg, algo, seed)
        evals = read_evals(rd / "evals.csv")
        validation = {p: v for p, v in score_curve(read_evals(rd / "select.csv"), case).items() if p in evals}
        play = selected_play(validation)
        if play is None:
            continue
        per_seed[seed] = {**_summarise(evals[play], case), "play": play, "validation_score": validation[play]}
        episodes += [e[case.score] for e in evals[play]]
    entry: dict[str, Any] = {"seeds_done": sorted(per_seed), "per_seed": per_seed}
    if per_seed:
        entry.update(_aggregate(per_seed, episodes))
    return entry


def _counts(values: Sequence[float]) -> dict[str, int]:
    vals = [int(v) for v in values]
    return {str(k): vals.count(k) for k in range(0, max(vals, default=0) + 1)}


def _train_collisions(plays_csv: Path) -> float:
    if not plays_csv.exists():
        return math.nan
    with plays_csv.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("phase") != "random"]
    last = rows[-250:]
    return float(np.mean([float(r["collisions"]) for r in last])) if last else math.nan


def report_markdown(report: dict[str, Any]) -> str:
    cfg = report["config"]
    case = case_of_report(report)
    name, definition = case.score_name, case.score_definition
    kwargs = cfg.get("env_kwargs") or {}
    reward = kwargs.get("reward", "paper")
    scene = kwargs.get("config") or {}
    setting = "the paper's reward and settings" if reward == "paper" else f"reward {json.dumps(reward)}"
    if scene:
        setting += f", scene config {json.dumps(scene, sort_keys=True)}"
    if kwargs.get("observe") not in (None, "heights"):
        setting += f", observation {kwargs['observe']}"
    lines = [
        f"# Case {case.name.upper()}, {cfg['seeds']} seeds x {cfg['plays']} plays from {cfg['precollect_plays']} "
        f"random plays ({cfg['backend']} backend, {setting})",
        "",
        f"{definition} after {cfg['plays']} plays, the mean over {cfg['eval_episodes']} deterministic episodes on "
        "held-out seeds per training seed; median and IQM over seeds with 95 % percentile-bootstrap intervals. "
        f"Return: the reward per evaluation play (mean over seeds), beside the {name}, so that a reward that pays "
        "for something else shows.",
        "",
        f"| policy | seeds | median {name} [95 % CI] | IQM {name} [95 % CI] | per-seed scores | "
        + "".join(f"{heading} (eval) | " for _, heading, _ in case.report_columns)
        + f"collisions per play (eval) | return per play (eval) | {name} (0/1/2/...) |",
        "|---|---|---|---|---|" + "---|" * len(case.report_columns) + "---|---|---|",
    ]
    for algo, e in report["algos"].items():
        lines.append(_entry_row(algo.upper(), e, cfg, case))
        if "selected" in e:
            lines.append(_entry_row(f"{algo.upper()}, best on validation seeds", e["selected"], cfg, case))
    for baseline_name, label in BASELINES.items():
        r = report.get(baseline_name)
        if r:
            counts = "/".join(str(c) for c in r["score_counts"].values())
            extra = "".join(f"{r[col] * scale:.1f} | " for col, _, scale in case.report_columns)
            lines.append(f"| {label} | {r['episodes']} episodes | {r['score']:.2f} (mean) | | | {extra}"
                         f"{r['collisions_per_play']:.2f} | {r['return']:.2f} | {counts} |")
    if cfg.get("select_episodes"):
        lines += ["", f"Best on validation seeds: each run's evaluated model with the highest mean {name} over "
                  f"{cfg['select_episodes']} episodes on validation seeds (from {SELECT_SEED}; neither training's nor "
                  "the held-out ones), scored on the held-out seeds as the rows above; the play it was taken at in "
                  "brackets."]
    lines += ["", f"Evaluation {name} (mean over episodes) per seed against plays:", ""]
    for algo, e in report["algos"].items():
        for seed, curve in e["curves"].items():
            pts = ", ".join(f"{p}: {v:.2f}" for p, v in curve.items())
            lines.append(f"- {algo.upper()} seed {seed}: {pts}")
    return "\n".join(lines) + "\n"


def _entry_row(label: str, e: dict[str, Any], cfg: dict[str, Any], case: Case) -> str:
    """One row of the report's table: an algorithm's final evaluation or its selected models."""
    if "median" not in e:
        return f"| {label} | 0 of {cfg['seeds']} done | | | | {'| ' * len(case.report_columns)}| | |"
    med, iqm = e["median"], e["iqm"]
    scores = ", ".join(f"{v['score']:.2f}" + (f" (play {int(v['play'])})" if "play" in v else "")
                       for v in e["per_seed"].values())
    counts = "/".join(str(c) for c in e["score_counts"].values())
    extra = "".join(f"{np.mean([v[col] for v in e['per_seed'].values()]) * scale:.1f} | "
                    for col, _, scale in case.report_columns)
    return (f"| {label} | {len(e['per_seed'])} | {med[0]:.2f} [{med[1]:.2f}, {med[2]:.2f}] | "
            f"{iqm[0]:.2f} [{iqm[1]:.2f}, {iqm[2]:.2f}] | {scores} | {extra}{e['collisions_per_play']:.2f} | "
            f"{e['return_per_play']:.2f} | {counts} |")


def case_of_report(report: dict[str, Any]) -> Case:
    """The case of a report (a report written before case B had no ``case``: case A)."""
    from agent.cases import CASES

    return CASES[report.get("case", "a")]


def draw_band(ax: Any, curves: dict[Any, dict[int, float]], line_label: str, band_label: str | None = None,
              colour: str | None = None) -> None:
    """The median over seeds of ``curves`` (``seed -> play -> score``) on ``ax``, the interquartile range shaded;
    plays no seed reached are left out. Nothing when there are no points."""
    plays = sorted({int(p) for c in curves.values() for p in c})
    if not plays:
        return
    grid = np.array([[c.get(p, np.nan) for p in plays] for c in curves.values()], dtype=float)
    ok = ~np.all(np.isnan(grid), axis=0)
    xs, g = np.array(plays)[ok], grid[:, ok]
    ax.fill_between(xs, np.nanpercentile(g, 25, axis=0), np.nanpercentile(g, 75, axis=0), color=colour, alpha=0.3,
                    label=band_label)
    ax.plot(xs, np.nanmedian(g, axis=0), color=colour, lw=2, label=line_label)


def plot_curves(report: dict[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algos = list(report["algos"])
    fig, axes = plt.subplots(1, max(1, len(algos)), figsize=(5 * max(1, len(algos)), 3.8), sharey=True,
                             squeeze=False)
    rnd = report["random"]
    for ax, algo in zip(axes[0], algos, strict=False):
        curves = {seed: {int(p): v for p, v in c.items()} for seed, c in report["algos"][algo]["curves"].items()}
        for c in curves.values():
            xs = sorted(c)
            ax.plot(xs, [c[p] for p in xs], color="0.75", lw=0.8)
        draw_band(ax, curves, "median over seeds", "IQR over seeds")
        if rnd:
            ax.axhline(rnd["score"], ls="--", color="k", lw=1, label="random policy")
        for name, style, colour in (("constant", ":", "tab:gray"), ("best_constant", "-.", "tab:orange"),
                                    ("oracle", "--", "tab:green")):
            if report.get(name):
                ax.axhline(report[name]["score"], ls=style, color=colour, lw=1, label=BASELINES[name])
        ax.set_title(f"{algo.upper()} ({sum(1 for c in curves.values() if c)} seeds with data)")
        ax.set_xlabel("training plays (after the random plays)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"{case_of_report(report).score_title}, eval")
    # below the axes, not over them (inside, it covered the SAC curve)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 4) or 1, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0.0, 0.06 * (1 + (len(labels) - 1) // 4), 1.0, 1.0))
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
