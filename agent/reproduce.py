"""``deepbuilder reproduce case-a|case-b``: a case's learning evidence end to end, resumable.

The plan, all under one output folder (default ``runs/reproduce-case-a``, ``runs/reproduce-case-b``)::

    data/random.npz            the paper's random plays (case A: 1000 plays; case B: 3334 plays of 30, the
                               paper's 100k actions), one set that every run starts from (as the paper's); with
                               ``buffer_per_seed`` one set per seed k, data/random_s<k>.npz
    <algo>_s<k>/               a training run (agent.train's layout) from that set, seed k, 3000 plays;
      evals.csv                every 250 plays (and at 0 and the end): 20 deterministic episodes on
                               held-out seeds (EVAL_SEED + 0..19, never used in training), one row per episode
      select.csv, snapshots/,  with ``select_episodes``: at every evaluation also that many episodes on validation
      best.json                seeds (SELECT_SEED + 0.., neither training's nor the held-out ones); best.json names
                               the play best on them and its model, snapshots/play_<N>.zip (the best and the best
                               up to the run's checkpoint are kept, the other evaluated models removed)
    random/evals.csv           the random policy on the same held-out seeds (the baseline)
    constant/evals.csv         the constant middle action on the same seeds (a second baseline: with the pose
                               action a constant drop point stacks by itself)
    oracle/evals.csv           the case's scripted oracle, which reads the true state (agent.baselines; where the
                               action is structure-relative, and in case A with the tip observation)
    best_constant/             with ``best_constant``: the constant action the cross-entropy method finds on
                               training seeds 0, 1 (action.json) and its evals.csv on the held-out seeds
    report.json, report.md     per algorithm: median and IQM of the score over seeds with 95 % bootstrap
                               intervals (scipy.stats.bootstrap), the distribution of scores, collisions per
                               play; the random baseline beside them
    curves.png                 the evaluation score against plays, one panel per algorithm (like the paper's
                               Figs. 4/5 and 14), median over seeds with the interquartile range shaded

Every step checks what is already there: a finished step is skipped, a training run is resumed from its
checkpoint, an evaluation already in ``evals.csv`` is not run again; so the same command continues after a
stop. The score of one seed is the mean over its evaluation episodes of the case's measure (``Case.score``):
case A the final stack (blocks in the tallest connected stack on the play field, the scene's stack measure),
case B the segments printed (the structure's segment count at the end of the play, the initial blocks not
counted). ``report.json`` keeps the mean of every evaluation column per seed beside the score. With
``select_episodes`` the report adds a second row per algorithm: the held-out score of each run's model that did best
on the validation seeds (checkpoint selection, as SB3's EvalCallback keeps a best model, but chosen on other seeds
than it is scored on, so that the choice does not flatter the score).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import signal
import time
from collections.abc import Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from agent.cases import Case, case_of
from agent.logs import csv_header, keep_rows
from services.credentials import without_secrets
from services.process import set_parent_death_signal

logger = logging.getLogger(__name__)

#: the first held-out evaluation seed; training and pre-collection use seeds below 10_000
EVAL_SEED = 100_000
#: the first validation seed of checkpoint selection (``select_episodes``): neither training's nor evaluation's
SELECT_SEED = 200_000
#: the columns of every evals.csv before the case's own (Case.eval_columns)
EVAL_KEYS = ("play", "episode", "seed")


@dataclass
class ReproduceConfig:
    out: str = "runs/reproduce-case-a"
    seeds: int = 5
    first_seed: int = 0
    algos: list[str] = field(default_factory=lambda: ["sac", "td3"])
    backend: str = "sb3"
    plays: int = 3000
    precollect_plays: int = 1000
    eval_every: int = 250
    eval_episodes: int = 20
    random_episodes: int = 100
    env_id: str = "deepbuilder/BlockStackingLocal-v0"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    jobs: int = 2
    #: one set of random plays per seed (independent seeds; 5x the pre-collection) instead of one for all
    buffer_per_seed: bool = False
    #: SAC's entropy coefficient (TrainConfig.sac_ent_coef); "auto" is the paper's (SB3's default)
    sac_ent_coef: str = "auto"
    #: SAC's target entropy per action dimension (TrainConfig.sac_target_entropy_per_dim; None: SB3's -1)
    sac_target_entropy_per_dim: float | None = None
    #: SAC's (sbx) pre-tanh mean penalty in the actor loss (TrainConfig.sac_mean_reg; 0: none)
    sac_mean_reg: float = 0.0
    #: SAC's (sbx) critic given action - observation for these index pairs (TrainConfig.sac_critic_relative)
    sac_critic_relative: list[list[int]] = field(default_factory=list)
    #: episodes on the validation seeds at every evaluation, for checkpoint selection (0: none)
    select_episodes: int = 0
    #: Adam's learning rate of every network (None: the case's, 3e-4)
    learning_rate: float | None = None
    #: SAC / TQC / CrossQ gradient steps per action, the replay ratio (None: the case's, 1)
    sac_gradient_steps_per_action: float | None = None
    #: search the best constant action (the cross-entropy method on training seeds 0, 1) as a baseline
    best_constant: bool = False

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.seeds))

    @property
    def case(self) -> Case:
        return case_of(self.env_id)


# ---------------------------------------------------------------------------------------------- evaluation
def _append_rows(path: Path, rows: Sequence[dict[str, Any]], case: Case) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    header = csv_header(path)
    new = header is None
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=header or [*EVAL_KEYS, *case.eval_columns], extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerows(rows)


def read_evals(path: Path) -> dict[int, list[dict[str, float]]]:
    """``evals.csv`` as ``play -> episode rows`` (numbers as floats); empty when the file is missing."""
    out: dict[int, list[dict[str, float]]] = {}
    if not path.exists():
        return out
    with path.open(newline="") as fh:
        for row in csv.DictReader(fh):
            out.setdefault(int(row["play"]), []).append({k: float(v) for k, v in row.items()})
    return out


def evaluate_at(model: Any, play: int, path: Path, cfg: ReproduceConfig, episodes: int | None = None,
                seed: int = EVAL_SEED) -> None:
    """Evaluate ``model`` (None: random actions) on ``episodes`` seeds from ``seed`` (default: the held-out seeds,
    ``eval_episodes`` or ``random_episodes``) and append the rows for ``play``."""
    from agent.evaluate import evaluate

    if play in read_evals(path):
        return
    if episodes is None:
        episodes = cfg.eval_episodes if model is not None else cfg.random_episodes
    result = evaluate(model, cfg.env_id, _env_kwargs(cfg, "eval"), episodes=episodes, seed=seed)
    _append_rows(path, [{"play": play, **r} for r in result["episodes"]], cfg.case)


def snapshot_path(rd: Path, play: int) -> Path:
    """Where checkpoint selection keeps the model evaluated at ``play`` (``deepbuilder eval`` loads it)."""
    return rd / "snapshots" / f"play_{play}.zip"


def selected_play(curve: dict[int, float]) -> int | None:
    """The play whose score in ``curve`` (``play -> score``) is highest, the earliest of a tie; None when empty."""
    return max(sorted(curve), key=lambda p: curve[p]) if curve else None


def evaluate_point(model: Any, play: int, rd: Path, cfg: ReproduceConfig) -> None:
    """One evaluation of a run at ``play``: the held-out episodes into ``evals.csv``; with ``select_episodes`` also
    the model kept as a snapshot, its validation episodes into ``select.csv`` and ``best.json`` updated."""
    evaluate_at(model, play, rd / "evals.csv", cfg)
    if cfg.select_episodes <= 0:
        return
    select = rd / "select.csv"
    if play not in read_evals(select):
        snap = snapshot_path(rd, play)
        snap.parent.mkdir(parents=True, exist_ok=True)
        model.save(snap)
    evaluate_at(model, play, select, cfg, episodes=cfg.select_episodes, seed=SELECT_SEED)
    write_best(rd, cfg)


def write_best(rd: Path, cfg: ReproduceConfig) -> None:
    """``best.json``: the play whose validation score (``select.csv``) is highest and its snapshot (None where it was
    not kept); no file while there is no score. Then the snapshots no longer needed are removed."""
    curve = score_curve(read_evals(rd / "select.csv"), cfg.case)
    best = selected_play(curve)
    path = rd / "best.json"
    if best is None:
        path.unlink(missing_ok=True)
        return
    snap = snapshot_path(rd, best)
    path.write_text(json.dumps({
        "play": best, "validation_score": curve[best], "model": str(snap.relative_to(rd)) if snap.exists() else None,
        "validation_seeds": [SELECT_SEED, SELECT_SEED + cfg.select_episodes - 1], "score": cfg.case.score}, indent=2))
    prune_snapshots(rd, curve)


def prune_snapshots(rd: Path, curve: dict[int, float]) -> list[int]:
    """Remove the snapshots but the best of ``curve`` (``play -> validation score``) and the best up to the run's
    checkpoint (what best.json falls back to when a resumed run trains the plays after its checkpoint again): a
    case B model is about 30 MB. Returns the plays kept."""
    state = rd / "checkpoint" / "state.json"
    ckpt = int(json.loads(state.read_text())["plays"]) if state.exists() else 0
    keep = {selected_play(curve), selected_play({p: v for p, v in curve.items() if p <= ckpt})}
    for snap in (rd / "snapshots").glob("play_*.zip"):
        if int(snap.stem.removeprefix("play_")) not in keep:
            snap.unlink()
    return sorted(p for p in keep if p is not None and snapshot_path(rd, p).exists())


class EvalEvery(BaseCallback):
    """Evaluates the learner every ``every`` plays (counted like the play logger: finished plays only)."""

    def __init__(self, cfg: ReproduceConfig, rd: Path, start_play: int) -> None:
        super().__init__()
        self.cfg, self.rd, self.plays = cfg, rd, start_play

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            if info.get("play") is None or self.plays >= self.cfg.plays:
                continue
            self.plays += 1
            if self.plays % self.cfg.eval_every == 0 and self.plays < self.cfg.plays:
                evaluate_point(self.model, self.plays, self.rd, self.cfg)
        return True


# ---------------------------------------------------------------------------------------------- the steps
def _env_kwargs(cfg: ReproduceConfig, session: str) -> dict[str, Any]:
    kwargs = dict(cfg.env_kwargs)
    if "manager_url" in kwargs:
        kwargs.setdefault("session", session)
    return kwargs


def buffer_path(cfg: ReproduceConfig, seed: int) -> Path:
    name = f"random_s{seed}.npz" if cfg.buffer_per_seed else "random.npz"
    return Path(cfg.out) / "data" / name


def buffer_seeds(cfg: ReproduceConfig) -> list[int]:
    """The seeds whose pre-collection runs: every seed, or the first one for the shared set."""
    return cfg.seed_list if cfg.buffer_per_seed else cfg.seed_list[:1]


def run_dir(cfg: ReproduceConfig, algo: str, seed: int) -> Path:
    return Path(cfg.out) / f"{algo}_s{seed}"


def precollect(cfg: ReproduceConfig, seed: int) -> str:
    """The random plays of ``seed`` (pre-collection seed); skipped when the file is there."""
    from agent.precollect import collect_random
    from agent.vec import make_vec_env

    out = buffer_path(cfg, seed)
    if out.exists():
        return f"precollect s{seed}: there"
    import torch

    torch.set_num_threads(1)
    venv = make_vec_env(cfg.env_id, 1, _env_kwargs(cfg, f"pre-s{seed}"), session=f"pre-s{seed}", seed=seed)
    try:
        data, figures = collect_random(venv, cfg.precollect_plays, seed=seed, plays_csv=out.with_suffix(".plays.csv"),
                                       progress=False)
    finally:
        venv.close()
    tmp = out.with_name(out.stem + ".tmp.npz")
    data.save(tmp, meta={"env": cfg.env_id, "seed": seed, **figures})
    tmp.rename(out)
    tmp.with_suffix(".json").rename(out.with_suffix(".json"))
    return f"precollect s{seed}: {figures['plays']} plays in {figures['seconds']:.0f} s"


def train_one(cfg: ReproduceConfig, algo: str, seed: int) -> str:
    """One training run with its evaluations; resumed from its checkpoint when there is one."""
    from agent.train import TrainConfig, train

    rd = run_dir(cfg, algo, seed)
    evals = rd / "evals.csv"
    done = read_evals(evals)
    if cfg.plays in done:
        return f"{algo} s{seed}: there"
    t0 = time.perf_counter()
    state = rd / "checkpoint" / "state.json"
    resume = state.exists()
    start = int(json.loads(state.read_text())["plays"]) if resume else 0
    # evaluations after the checkpoint belong to plays that are trained again (a run stopped between the two)
    for path in (evals, rd / "select.csv"):
        if dropped := keep_rows(path, lambda r: int(r["play"]) <= start):
            logger.info("%s: %d evaluation rows after play %d dropped (those plays are trained again)", path, dropped,
                        start)
    done = read_evals(evals)
    if cfg.select_episodes > 0:
        write_best(rd, cfg)
    tc = TrainConfig(algo=algo, backend=cfg.backend, run_dir=str(rd), env_id=cfg.env_id,  # type: ignore[arg-type]
                     env_kwargs=_env_kwargs(cfg, f"{algo}-s{seed}"), plays=cfg.plays, seed=seed,
                     session=f"{algo}-s{seed}", buffer=str(buffer_path(cfg, seed)), progress_bar=False,
                     sac_ent_coef=cfg.sac_ent_coef, learning_rate=cfg.learning_rate,
                     sac_target_entropy_per_dim=cfg.sac_target_entropy_per_dim,
                     sac_mean_reg=cfg.sac_mean_reg if algo == "sac" else 0.0,
                     sac_critic_relative=cfg.sac_critic_relative if algo == "sac" else [],
                     sac_gradient_steps_per_action=cfg.sac_gradient_steps_per_action)
    if start < cfg.plays:
        if start == 0 and (0 not in done or (cfg.select_episodes > 0 and 0 not in read_evals(rd / "select.csv"))):
            # the learner before any update: what the pre-collected plays alone give (the curve's first point)
            _evaluate_untrained(tc, rd, cfg)
        train(tc, resume=resume, callbacks=[EvalEvery(cfg, rd, start)])
    from agent.evaluate import load_policy

    evaluate_point(load_policy(rd), cfg.plays, rd, cfg)
    return f"{algo} s{seed}: {cfg.plays} plays in {time.perf_counter() - t0:.0f} s"


def _evaluate_untrained(tc: Any, rd: Path, cfg: ReproduceConfig) -> None:
    from agent.train import build_model
    from agent.vec import make_vec_env

    venv = make_vec_env(tc.env_id, 1, tc.env_kwargs, session=f"{tc.session}-init", seed=tc.seed)
    try:
        evaluate_point(build_model(tc, venv), 0, rd, cfg)
    finally:
        venv.close()


#: the baselines beside the runs (their folders) and their labels in the report
BASELINES = {"random": "random", "constant": "constant middle action",
             "best_constant": "best constant action (searched on training seeds)",
             "oracle": "scripted oracle (reads the true state)"}


class ConstantPolicy:
    """Always the same action (the middle of the action box by default): a baseline that the random one misses --
    with the pose action a constant drop point stacks by itself until the stack reaches the drop height.
    ``size``: the action's length (case A 6, case B 7)."""

    def __init__(self, action: np.ndarray | None = None, size: int = 6) -> None:
        self.action = np.zeros(size, dtype=np.float32) if action is None else np.asarray(action, dtype=np.float32)

    def predict(self, obs: Any, deterministic: bool = True) -> tuple[np.ndarray, None]:
        return self.action.copy(), None


def baseline(cfg: ReproduceConfig) -> str:
    """The random policy (``random_episodes`` on the held-out seeds) and the constant middle action
    (``eval_episodes``, deterministic like the learners' evaluations) beside the runs."""
    path = Path(cfg.out) / "random" / "evals.csv"
    path.parent.mkdir(parents=True, exist_ok=True)
    evaluate_at(None, 0, path, cfg)
    constant = Path(cfg.out) / "constant" / "evals.csv"
    constant.parent.mkdir(parents=True, exist_ok=True)
    evaluate_at(ConstantPolicy(size=_action_size(cfg)), 0, constant, cfg)
    state_baselines(cfg)
    return "baselines: there"


def state_baselines(cfg: ReproduceConfig) -> None:
    """The references that need the env: the case's scripted oracle, which reads the true state
    (``oracle/evals.csv``; none where the action or the observation does not let it, :func:`agent.baselines.
    oracle_for`), and with ``best_constant`` the constant action the cross-entropy method finds on training seeds
    (``best_constant/evals.csv``, its action in ``best_constant/action.json``). Skipped when there."""
    import gymnasium as gym

    import agent.envs  # noqa: F401  (registration)
    from agent.baselines import AsModel, best_constant, oracle_for

    out = Path(cfg.out)
    env = gym.make(cfg.env_id, **_env_kwargs(cfg, "baselines"))
    try:
        oracle = oracle_for(cfg.case, env)
        if oracle is not None and not (out / "oracle" / "evals.csv").exists():
            evaluate_at(AsModel(oracle), 0, out / "oracle" / "evals.csv", cfg, episodes=cfg.eval_episodes)
        if cfg.best_constant and not (out / "best_constant" / "evals.csv").exists():
            size = int(np.prod(env.action_space.shape or (0,)))
            found = best_constant(env, cfg.case, list(range(2)), cfg.case.score, size=size, iterations=4,
                                  population=10)
            (out / "best_constant").mkdir(parents=True, exist_ok=True)
            (out / "best_constant" / "action.json").write_text(json.dumps(
                {"action": found.action.tolist(), "training_score": found.score, "history": found.history,
                 "searched_on_seeds": [0, 1], "by": cfg.case.score}))
            evaluate_at(ConstantPolicy(found.action), 0, out / "best_constant" / "evals.csv", cfg,
                        episodes=cfg.eval_episodes)
    finally:
        env.close()


def _action_size(cfg: ReproduceConfig) -> int:
    import gymnasium as gym

    import agent.envs  # noqa: F401  (registration)

    env = gym.make(cfg.env_id, **_env_kwargs(cfg, "action-size"))
    try:
        return int(np.prod(env.action_space.shape or (1,)))
    finally:
        env.close()


def _task(kind: str, cfg: ReproduceConfig, algo: str, seed: int) -> str:
    from services.logging import configure_logging

    configure_logging("WARNING")
    if kind == "precollect":
        return precollect(cfg, seed)
    if kind == "baseline":
        return baseline(cfg)
    return train_one(cfg, algo, seed)


def plays_done(cfg: ReproduceConfig) -> int:
    """Plays finished so far over every step (pre-collection and training), for the progress bar."""
    total = 0
    for seed in buffer_seeds(cfg):
        pre = buffer_path(cfg, seed)
        total += cfg.precollect_plays if pre.exists() else _lines(pre.with_suffix(".plays.csv"))
    for seed in cfg.seed_list:
        for algo in cfg.algos:
            total += min(cfg.plays, _lines(run_dir(cfg, algo, seed) / "plays.csv"))
    return total


def advance(bar: Any, done: int) -> None:
    """Show ``done`` plays on the tqdm ``bar``. A resumed run first drops the plays logged after its last checkpoint,
    so the count can fall below where the bar began: the bar then begins there, so that its rate and time left stay
    positive (they count from ``bar.initial``). A disabled bar shows nothing."""
    if bar.disable:
        return
    if done < bar.initial:
        bar.initial = done
    bar.n = done
    bar.refresh()


def _lines(path: Path) -> int:
    if not path.exists():
        return 0
    with path.open() as fh:
        return max(0, sum(1 for _ in fh) - 1)


def job_pool(jobs: int) -> ProcessPoolExecutor:
    """``jobs`` spawned processes that end with this one: a killed ``reproduce`` (SIGTERM, SIGKILL, Ctrl-C) leaves
    no run training on into its folder beside the next one that continues it (Linux: a parent-death signal)."""
    return ProcessPoolExecutor(max_workers=max(1, int(jobs)), mp_context=get_context("spawn"),
                               initializer=set_parent_death_signal, initargs=(signal.SIGTERM,))


def reproduce(cfg: ReproduceConfig, progress: bool = True) -> dict[str, Any]:
    """Run every missing step (``cfg.jobs`` at a time, each in its own process), then write the report."""
    from tqdm import tqdm

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "data").mkdir(exist_ok=True)
    _check_config(out, cfg)
    total = len(buffer_seeds(cfg)) * cfg.precollect_plays + len(cfg.seed_list) * len(cfg.algos) * cfg.plays
    bar = tqdm(total=total, initial=plays_done(cfg), unit="play", disable=not progress,
               desc=f"case {cfg.case.name.upper()}")
    with job_pool(cfg.jobs) as pool:
        pending: dict[Future[str], tuple[str, str, int]] = {pool.submit(_task, "baseline", cfg, "", 0): ("b", "", 0)}
        for seed in buffer_seeds(cfg):
            pending[pool.submit(_task, "precollect", cfg, "", seed)] = ("precollect", "", seed)
        queued = [(algo, seed) for seed in cfg.seed_list for algo in cfg.algos]
        while pending:
            finished, _ = wait(pending, timeout=10, return_when=FIRST_COMPLETED)
            for fut in finished:
                kind, _algo, seed = pending.pop(fut)
                logger.info("%s", fut.result())  # a failed step raises here, after the others stopped
                if kind == "precollect":
                    for algo, s in [q for q in queued if not cfg.buffer_per_seed or q[1] == seed]:
                        pending[pool.submit(_task, "train", cfg, algo, s)] = ("train", algo, s)
                        queued.remove((algo, s))
            advance(bar, plays_done(cfg))
    bar.close()
    report = write_report(cfg)
    return report


def _check_config(out: Path, cfg: ReproduceConfig) -> None:
    """A folder belongs to one plan: continuing it with other settings would mix two experiments. More seeds and
    more plays are the changes allowed (the same runs, more of them beside, or each trained on from its checkpoint:
    its first plays stay as they were): the plan is extended. A plan written before a setting existed continues
    with that setting at its default."""
    path = out / "reproduce.json"
    mine = {k: v for k, v in without_secrets(asdict(cfg)).items() if k not in ("jobs", "out")}
    if path.exists():
        # a setting added after the plan was written has its default there (the behaviour before it existed)
        saved = {**asdict(ReproduceConfig()), **json.loads(path.read_text())}
        theirs = {k: v for k, v in saved.items() if k not in ("jobs", "out")}
        diff = {k: (theirs.get(k), mine.get(k)) for k in set(theirs) | set(mine) if theirs.get(k) != mine.get(k)}
        growing = set(diff) <= {"seeds", "plays"} and all(int(mine[k]) > int(theirs[k]) for k in diff)
        if diff and growing:
            logger.info("%s: the plan grows: %s", path, ", ".join(f"{k} {theirs[k]} -> {mine[k]}" for k in diff))
        elif diff:
            hint = (" (more seeds or plays may be added to a plan; fewer may not)"
                    if set(diff) & {"seeds", "plays"} else "")
            raise ValueError(f"expected the settings of {path} to continue it, got other values: {diff}{hint}")
        else:
            return
    path.write_text(json.dumps(without_secrets(asdict(cfg)), indent=2))  # no credential (issue 33)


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


def write_report(cfg: ReproduceConfig) -> dict[str, Any]:
    out, case = Path(cfg.out), cfg.case
    report: dict[str, Any] = {"config": without_secrets(asdict(cfg)), "case": case.name, "score": case.score,
                              "algos": {}, "random": None, "constant": None, "best_constant": None, "oracle": None}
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


def _selected(cfg: ReproduceConfig, algo: str, seeds: list[int]) -> dict[str, Any]:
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
