"""``deepbuilder reproduce`` and ``deepbuilder plot``: a case's learning evidence over seeds, and learning curves."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from agent import cases, learners
from agent.cli.common import (
    LOCAL_ENV,
    Formatter,
    UsageError,
    actor_relative,
    add_actor_relative,
    add_critic_relative,
    add_mean_reg,
    add_plan,
    add_replay_ratio,
    add_target_entropy,
    check_replay_ratio,
    critic_relative,
    env_args,
    env_kwargs,
    reachable,
    sac_options,
)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from agent.reproduce import ReproduceConfig, reproduce
    from agent.reproduce_report import write_report

    case = cases.CASES[args.case[-1]]
    if not args.env_explicit:  # the case's in-process env
        args.env = case.local_env
    if cases.case_of(args.env) is not case:
        raise SystemExit(f"expected an env of case {case.name} for reproduce {args.case}, got --env {args.env} "
                         f"(case {cases.case_of(args.env).name})")
    config = json.loads(args.config)
    if not isinstance(config, dict):
        raise SystemExit(f"expected --config to be a JSON object, got {args.config!r}")
    if args.select_episodes < 0 or (args.lr is not None and not args.lr > 0):
        raise SystemExit(f"expected --select-episodes >= 0 and --lr > 0, got {args.select_episodes} and {args.lr}")
    utd = args.gradient_steps_per_action
    check_replay_ratio(utd)
    mean_reg = args.mean_reg or 0.0
    try:
        if mean_reg:  # a SAC term: the plan's other algorithms train without it
            learners.check_mean_reg(args.backend, "sac" if "sac" in args.algos else args.algos[0], mean_reg)
    except ValueError as exc:
        raise UsageError(f"deepbuilder reproduce: {exc}") from None
    pairs = critic_relative(args, args.backend, "sac", args.env, env_kwargs(args)) if "sac" in args.algos else []
    actor_pairs = actor_relative(args, args.backend, "sac", args.env, env_kwargs(args)) if "sac" in args.algos else []
    sac_options(args, actor_pairs, args.backend, "sac" if "sac" in args.algos else args.algos[0])
    for algo in args.algos if args.n_critics is not None else ():  # every learner of the plan takes them
        try:
            learners.check_n_critics(args.n_critics, algo)
        except ValueError as exc:
            raise UsageError(f"deepbuilder reproduce: {exc}") from None
    cfg = ReproduceConfig(
        out=args.out or f"runs/reproduce-{args.case}", seeds=args.seeds, first_seed=args.first_seed,
        algos=list(args.algos), backend=args.backend, plays=args.plays,
        precollect_plays=case.precollect_plays if args.precollect is None else args.precollect,
        eval_every=args.eval_every, eval_episodes=args.eval_episodes, random_episodes=args.random_episodes,
        env_id=args.env,
        env_kwargs=reachable(env_kwargs(args)) if args.env != case.local_env or config or args.reward or args.action
        or args.observe or args.aim or args.success_stack is not None or args.play_length is not None
        or args.straight_down else {},
        jobs=args.jobs,
        buffer_per_seed=args.buffer_per_seed,
        sac_ent_coef=args.ent_coef,
        sac_target_entropy_per_dim=args.target_entropy,
        sac_mean_reg=mean_reg,
        sac_critic_relative=pairs,
        sac_actor_relative=actor_pairs,
        sac_mean_reg_offset=args.mean_reg_offset,
        sac_critic_layer_norm=args.critic_layer_norm,
        n_step=args.n_step or 1,
        n_critics=args.n_critics or 2,
        select_episodes=args.select_episodes,
        best_constant=args.best_constant,
        learning_rate=args.lr,
        sac_gradient_steps_per_action=utd,
    )
    report = write_report(cfg) if args.report_only else reproduce(cfg, progress=not args.no_progress)
    print(Path(cfg.out) / "report.md")
    print((Path(cfg.out) / "report.md").read_text())
    return 0 if report else 1


def cmd_plot(args: argparse.Namespace) -> int:
    from agent.plots import plot_runs

    runs: dict[str, str] = {}
    for item in args.runs:
        label, sep, path = item.partition("=")
        runs[label if sep else Path(item).name] = path if sep else item
    for label, path in runs.items():
        csv_path = Path(path) / "plays.csv" if Path(path).is_dir() else Path(path)
        if not csv_path.exists():
            raise SystemExit(f"deepbuilder plot: expected a run folder with plays.csv (or a plays.csv) for {label!r}, "
                             f"got {path!r}: {csv_path} does not exist")
    try:
        print(plot_runs(runs, args.out, window=args.window))
    except ValueError as exc:
        raise SystemExit(f"deepbuilder plot: {exc}") from None
    return 0


def add_parser(sub: Any) -> None:
    """Register ``reproduce`` and ``plot``."""
    from agent.learners import ALL_ALGOS, BACKENDS

    r = sub.add_parser(
        "reproduce", help="a case's learning evidence end to end: seeds x algorithms, evaluations, report",
        description="A case as the paper ran it, over several seeds: random plays (case a: 1000; case b: 3334 "
        "plays of 30 prints, the paper's 100k actions), then per seed SAC and TD3 for 3000 plays each from them, "
        "an evaluation of 20 deterministic episodes on held-out seeds every 250 plays, the random policy and a "
        "constant action on the same seeds, and a report (median and IQM with 95 % bootstrap intervals, the "
        "distribution of the score -- case a: final stack in blocks, case b: segments printed -- and collisions) "
        "with a learning-curve PNG. Resumable: run the same command again to continue, or with more --seeds or --plays "
        "to extend the plan (each run trains on from its checkpoint). How long on the 2-core machine "
        "(bench/RESULTS.md): case a, a 3000-play SAC run ~50 min "
        "with sb3 and ~30 min with --backend sbx on an idle machine; the whole plan (5 seeds x SAC + TD3, 31,000 "
        "plays) ran at ~1.1 plays/s with --backend sbx and 2 jobs, about 8 hours; case b, a printed action costs "
        "~0.1-0.16 s and a random one ~0.013-0.06 s, the 100k random actions 25-90 min and a 3000-play run 90k "
        "actions and as many gradient steps: several hours per run, days for 5 seeds x 2 algorithms (use fewer "
        "--plays first). Case b with and without permission to seed: two plans, the second with --config "
        "'{\"seed_on_table\": false}'.",
        formatter_class=Formatter,
    )
    r.add_argument("case", choices=("case-a", "case-b"))
    r.add_argument("--seeds", type=int, default=5,
                   help="training seeds per algorithm (run again with more to extend a plan)")
    r.add_argument("--first-seed", type=int, default=0, help="seeds are FIRST .. FIRST + SEEDS - 1")
    r.add_argument("--algos", nargs="+", choices=ALL_ALGOS, default=["sac", "td3"], help="algorithms side by side")
    r.add_argument("--backend", choices=BACKENDS, default="sb3", help="learner backend")
    r.add_argument("--plays", type=int, default=3000, help="training plays per run")
    r.add_argument("--precollect", type=int, default=None, help="random plays before training (default: the "
                   "paper's, case a 1000, case b 3334)")
    r.add_argument("--eval-every", type=int, default=250, help="plays between evaluations")
    r.add_argument("--eval-episodes", type=int, default=20, help="deterministic episodes per evaluation")
    r.add_argument("--random-episodes", type=int, default=100, help="episodes of the random baseline")
    r.add_argument("--jobs", type=int, default=2, help="runs at a time, each in its own process")
    r.add_argument("--ent-coef", default="auto", help="SAC's entropy coefficient: auto (the paper's), auto_0.1 or a "
                   "fixed number")
    add_target_entropy(r)
    add_mean_reg(r)
    add_critic_relative(r)
    add_actor_relative(r)
    r.add_argument("--select-episodes", type=int, default=0,
                   help="checkpoint selection: at every evaluation also this many episodes on validation seeds; "
                   "best.json names the model best on them (kept in snapshots/), and the report adds its held-out "
                   "score (0: none)")
    r.add_argument("--lr", type=float, default=None, help="Adam learning rate of every network (default: the case's, "
                   "3e-4)")
    add_replay_ratio(r)
    add_plan(r)
    r.add_argument("--best-constant", action="store_true",
                   help="add the best constant action as a baseline: the cross-entropy method over constant actions "
                   "on training seeds 0, 1 (4 rounds of 10), scored on the held-out seeds (the scripted oracle, "
                   "which reads the true state, is added wherever the action and observation let it)")
    r.add_argument("--buffer-per-seed", action="store_true",
                   help="pre-collect the random plays once per seed (default: one set for every run, as the paper)")
    r.add_argument("--out", default=None, help="the plan's folder (default: runs/reproduce-<case>)")
    r.add_argument("--report-only", action="store_true", help="write the report of what is there, run nothing")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    env_args(r, default_env=LOCAL_ENV, case_option=False)
    r.set_defaults(fn=cmd_reproduce)

    pl = sub.add_parser("plot", help="learning curves PNG, runs side by side", formatter_class=Formatter)
    pl.add_argument("runs", nargs="+", help="LABEL=RUN_DIR (or plays.csv)")
    pl.add_argument("--out", default="runs/curves.png", help="the PNG to write")
    pl.add_argument("--window", type=int, default=50, help="plays in the rolling mean")
    pl.set_defaults(fn=cmd_plot)
