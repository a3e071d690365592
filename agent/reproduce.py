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
    report.json, report.md,    the report of what is there (:mod:`agent.reproduce_report`, which reads the folder
    curves.png                 back: the score, its intervals over seeds, the learning curves)

Every step checks what is already there: a finished step is skipped, a training run is resumed from its
checkpoint, an evaluation already in ``evals.csv`` is not run again; so the same command continues after a
stop; then the report is written. A folder holds one plan (``reproduce.json``): more seeds or more plays extend it,
any other setting changed is refused.
"""

from __future__ import annotations

import csv
import json
import logging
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
from agent.reproduce_report import SELECT_SEED, read_evals, run_dir, score_curve, selected_play, write_report
from services.credentials import without_secrets
from services.process import set_parent_death_signal

logger = logging.getLogger(__name__)

#: the first held-out evaluation seed; training and pre-collection use seeds below 10_000
EVAL_SEED = 100_000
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
    #: SAC's (sbx) actor anchored on the observation at these index pairs (TrainConfig.sac_actor_relative); the
    #: baselines then gain the best constant in its frame (``best_constant_relative/``)
    sac_actor_relative: list[list[int]] = field(default_factory=list)
    #: the mean penalty on the anchored actor's offset (TrainConfig.sac_mean_reg_offset)
    sac_mean_reg_offset: bool = False
    #: SAC's (sbx) critic with layer normalisation (TrainConfig.sac_critic_layer_norm)
    sac_critic_layer_norm: bool = False
    #: SAC / TD3 / TQC: their critics (TrainConfig.n_critics)
    n_critics: int = 2
    #: the critic's n-step targets (TrainConfig.n_step; 1: one step)
    n_step: int = 1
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
                     sac_actor_relative=cfg.sac_actor_relative if algo == "sac" else [],
                     sac_mean_reg_offset=cfg.sac_mean_reg_offset and algo == "sac",
                     sac_critic_layer_norm=cfg.sac_critic_layer_norm and algo == "sac", n_step=cfg.n_step,
                     n_critics=cfg.n_critics, sac_gradient_steps_per_action=cfg.sac_gradient_steps_per_action)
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
    (``best_constant/evals.csv``, its action in ``best_constant/action.json``), and with ``sac_actor_relative`` as
    well the best constant in that actor's frame (``best_constant_relative/``). Skipped when there."""
    import gymnasium as gym

    import agent.envs  # noqa: F401  (registration)
    from agent.baselines import AsModel, RelativeConstantPolicy, best_constant, oracle_for
    from agent.baselines import ConstantPolicy as BaselineConstant

    out = Path(cfg.out)
    env = gym.make(cfg.env_id, **_env_kwargs(cfg, "baselines"))
    try:
        oracle = oracle_for(cfg.case, env)
        if oracle is not None and not (out / "oracle" / "evals.csv").exists():
            evaluate_at(AsModel(oracle), 0, out / "oracle" / "evals.csv", cfg, episodes=cfg.eval_episodes)
        pairs = cfg.sac_actor_relative
        searches: list[tuple[str, Any, dict[str, Any]]] = [("best_constant", BaselineConstant, {})]
        if pairs:
            searches.append(("best_constant_relative", lambda a: RelativeConstantPolicy(a, pairs), {"pairs": pairs}))
        for name, policy_of, extra in searches if cfg.best_constant else []:
            if (out / name / "evals.csv").exists():
                continue
            size = int(np.prod(env.action_space.shape or (0,)))
            found = best_constant(env, cfg.case, list(range(2)), cfg.case.score, size=size, iterations=4,
                                  population=10, policy_of=policy_of)
            (out / name).mkdir(parents=True, exist_ok=True)
            (out / name / "action.json").write_text(json.dumps(
                {"action": found.action.tolist(), **extra, "training_score": found.score, "history": found.history,
                 "searched_on_seeds": [0, 1], "by": cfg.case.score}))
            evaluate_at(AsModel(policy_of(found.action)), 0, out / name / "evals.csv", cfg,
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
