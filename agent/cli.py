"""``deepbuilder``: train, evaluate, pre-collect and plot (the console script ``agent.cli:main``).

Examples (case study A, block stacking, is the default; ``--case b`` is case study B, 3D printing)::

    deepbuilder precollect --plays 1000 --n-envs 2 --out data/random_1000.npz
    deepbuilder train --algo sac --plays 3000 --buffer data/random_1000.npz --run-dir runs/sac
    deepbuilder train --resume --run-dir runs/sac --plays 4000
    deepbuilder eval runs/sac --episodes 20
    deepbuilder plot SAC=runs/sac TD3=runs/td3 --out runs/curves.png

    deepbuilder precollect --case b --plays 3334 --out data/print_random.npz
    deepbuilder train --case b --algo sac --plays 5000 --buffer data/print_random.npz --run-dir runs/print-sac
    deepbuilder eval runs/print-sac --episodes 10 --renders runs/print-sac/renders
    deepbuilder plot SAC=runs/print-sac --out runs/print-curves.png

By default every session runs on the instance manager (``deepbuilder/BlockStacking-v0``, or
``deepbuilder/Printing-v0`` with ``--case b``; ``--manager-url``; start it with ``make up``); ``--local``
(``deepbuilder/BlockStackingLocal-v0`` / ``deepbuilder/PrintingLocal-v0``) runs the scene in this process.
The training settings (discount, batch, tau, net, schedule) are the paper's for the case (``agent.cases``);
``eval``, ``plot`` and ``train --resume`` read a run's case from its files. ``reproduce`` runs case A in-process
by default (a benchmark). Ctrl-C in ``train`` saves a checkpoint and says how to resume.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path
from typing import Any, cast

from agent import cases
from agent.envs import scene_api
from services.logging import configure_logging

logger = logging.getLogger(__name__)

#: case A's ids through the instance manager (the default: a thin client over HTTP) and in-process (``--local``);
#: ``--case b`` picks case B's (``agent.cases.CASE_B``)
MANAGER_ENV = cases.CASE_A.manager_env
LOCAL_ENV = cases.CASE_A.local_env
DEFAULT_ENV = MANAGER_ENV


class Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in its help, unless the help says it already or there is none (flags, None)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        return super()._get_help_string(action)


#: ``--observe``: case A's observations (from the light scene_api, so that the CLI's help does not import the env)
OBSERVE_CHOICES = scene_api.OBSERVATIONS

#: ``--action``: the scene config keys of each action parameterisation
ACTIONS: dict[str, dict[str, str]] = {
    "joints": {"action_mode": "joints"},
    "pose": {"action_mode": "pose"},
    "structure": {"action_mode": "pose", "pose_height": "structure"},
}


def _env_args(p: argparse.ArgumentParser, default_env: str = MANAGER_ENV, case_option: bool = True) -> None:
    g = p.add_argument_group("environment")
    ids = "; ".join(f"case {c.name}: {c.manager_env} / {c.local_env}" for c in cases.CASES.values())
    g.add_argument("--env", default=None,
                   help=f"env id, through the instance manager or in this process ({ids}; agent.envs.ENV_IDS) "
                   f"(default: {default_env}, or the --case's)")
    if case_option:
        g.add_argument("--case", dest="case_study", choices=tuple(cases.CASES), default=None,
                       help="the case study: a (block stacking, 20 drops a play) or b (3D printing, 30 prints a "
                       "play); picks its env id through the manager, or in this process with --local (default: "
                       "a, or the --env's)")
    g.add_argument("--local", action="store_true", help="in-process, without the services (the case's local id, "
                   f"e.g. --env {LOCAL_ENV})")
    g.add_argument("--manager-url", default="http://127.0.0.1:8000", help="the instance manager (make up starts it)")
    g.add_argument("--token", default=None, help="admin bearer token (default: $DEEPBUILDER_TOKEN; not needed for "
                   "your own sessions)")
    g.add_argument("--config", default="{}", help="the scene's config as JSON, e.g. '{\"screenshots\": true}' "
                   "(case b: '{\"seed_on_table\": false}' forbids seeding on the table)")
    g.add_argument("--action", choices=tuple(ACTIONS), default=None,
                   help="the action parameterisation (sets the scene config's action_mode and pose_height): joints "
                   "(the paper's), pose (TCP position over the field, lean, yaw, by IK) or structure (pose with the "
                   "height relative to what lies under the tool: case a, the held block's clearance above it; case "
                   "b, the candidate's depth into it) (default: the --config's, else joints)")
    g.add_argument("--observe", choices=OBSERVE_CHOICES, default=None,
                   help="case a: what the agent sees -- heights (the paper's 12 x 12 height field) or heights+tip "
                   "(and the tallest stack's top: x, y over the field, height, blocks) (default: heights)")
    g.add_argument("--screenshots", action="store_true", help="save a screenshot after every action (off: the "
                   "images zip stays empty)")
    g.add_argument("--obs-noise", type=float, default=None, help="std of the observation noise (default: the env's, "
                   "0.01)")
    g.add_argument("--reward", default=None, help="the reward: a preset (case a: paper; stack -- growth rising "
                   "with the stack's level; net -- the paper's, and levels a stack loses give back their growth, so "
                   "that knocking a stack down and building it again pays nothing; case b: paper, original) or a JSON "
                   "object of fields over a preset (case a: agent.rewards.RewardParams, e.g. '{\"growth_per_level\": "
                   "0.5}'; case b: agent.rewards_printing.PrintRewardParams, e.g. '{\"proximity_when\": "
                   "\"printable\"}': proximity paid only with a printable candidate) (default: paper)")
    g.add_argument("--scene-target", default=None, help="in-process ids: another scene class, 'module:Class'")
    p.set_defaults(default_env=default_env)


def resolve_env(env: str | None, case: str | None, local: bool, default_env: str = MANAGER_ENV) -> str:
    """The env id of ``--env`` / ``--case`` / ``--local``: ``--env`` as given (``--local`` turns it into its case's
    in-process id); else the ``--case``'s (default: ``default_env``'s case) manager id, or its local id with
    ``--local``. ``--case`` that contradicts ``--env`` exits with both."""
    if env is not None and case is not None and cases.case_of(env).name != case:
        raise SystemExit(f"expected --env of case {case} with --case {case}, got --env {env} (case "
                         f"{cases.case_of(env).name})")
    if env is not None:
        return cases.case_of(env).local_env if local else env
    if case is None:
        return cases.case_of(default_env).local_env if local else default_env
    chosen = cases.CASES[case]
    return chosen.local_env if local else chosen.manager_env


def require_manager(url: str) -> None:
    """Exit with what to do when the instance manager does not answer at ``url``."""
    import httpx

    try:
        httpx.get(url.rstrip("/") + "/healthz", timeout=3.0).raise_for_status()
    except httpx.HTTPError as exc:
        raise SystemExit(
            f"deepbuilder: expected the instance manager at {url}, got no answer ({exc.__class__.__name__}: {exc}).\n"
            f"  Start the platform in another shell with `make up` (or pass --manager-url), or run the scene in\n"
            f"  this process without the services: add --local."
        ) from None


def reachable(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` of an env, after checking that the manager they name (if any) answers."""
    if "manager_url" in kwargs:
        require_manager(kwargs["manager_url"])
    return kwargs


def _env_id(args: argparse.Namespace) -> str:
    """``args.env`` as ``main`` resolved it (or resolved now, for a namespace straight from the parser)."""
    if getattr(args, "env_resolved", False):
        return str(args.env)
    case = getattr(args, "case_study", None)
    return resolve_env(args.env, case, args.local, getattr(args, "default_env", MANAGER_ENV))


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    from agent.envs import ENVS

    env_id = _env_id(args)
    spec = {e.id: e for e in ENVS}.get(env_id)
    config = json.loads(args.config)
    if not isinstance(config, dict):
        raise SystemExit(f"expected --config to be a JSON object, got {args.config!r}")
    if args.screenshots:
        config[cases.case_of(env_id).screenshot_config_key] = True
    if getattr(args, "action", None):
        config.update(ACTIONS[args.action])
    kwargs: dict[str, Any] = {"config": config}
    if getattr(args, "observe", None):
        if cases.case_of(env_id) is not cases.CASE_A:
            raise SystemExit(f"expected no --observe for case {cases.case_of(env_id).name} (its observation is the "
                             f"encoded SDF; the encoder is a scene config key), got --observe {args.observe}")
        kwargs["observe"] = args.observe
    if spec is None or spec.needs_manager:
        kwargs["manager_url"] = args.manager_url
        token = args.token or os.environ.get("DEEPBUILDER_TOKEN")
        if token:
            kwargs["token"] = token
    if args.obs_noise is not None:
        kwargs["obs_noise_std"] = args.obs_noise
    if args.scene_target:
        kwargs["scene_target"] = args.scene_target
    if args.reward is not None:
        reward = args.reward.strip()
        kwargs["reward"] = json.loads(reward) if reward.startswith("{") else reward
    return kwargs


def cmd_train(args: argparse.Namespace) -> int:
    import signal

    from agent import learners
    from agent.cluster.cli import cluster_config
    from agent.learners import Backend
    from agent.train import Algo, TrainConfig, train

    # a shell without job control starts `deepbuilder train &` with SIGINT ignored, and Python keeps an ignored
    # SIGINT: then `kill -INT` (or a supervisor's Ctrl-C) would not checkpoint the run. Training always takes it.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)

    run_dir = Path(args.run_dir)
    if args.resume:
        cfg = TrainConfig.load(run_dir / "run.json")
        for name in ("backend", "algo"):
            given = getattr(args, name)
            if given is not None and given != getattr(cfg, name):
                raise SystemExit(
                    f"expected --{name} {getattr(cfg, name)} (or none) to resume {run_dir}, got --{name} {given}"
                )
        for flag, name in (("lr", "learning_rate"), ("gamma", "gamma"), ("batch_size", "batch_size"), ("tau", "tau")):
            given = getattr(args, flag)
            if given is not None and given != getattr(cfg, name):
                raise SystemExit(f"expected --{flag.replace('_', '-')} {getattr(cfg, name)} (or none) to resume "
                                 f"{run_dir}: a resumed run keeps run.json's settings, got {given}")
        if args.plays is not None:
            cfg.plays = args.plays
        cfg.progress_bar = not args.no_progress
        if not cfg.cluster:
            reachable(cfg.env_kwargs)
    else:
        algo, backend = args.algo or "sac", args.backend or "sb3"
        try:
            learners.check(backend, algo)
        except ValueError as exc:
            raise SystemExit(f"deepbuilder train: {exc}") from None
        cfg = TrainConfig(
            algo=cast(Algo, algo),
            backend=cast(Backend, backend),
            run_dir=str(run_dir),
            env_id=args.env,
            env_kwargs=env_kwargs(args) if args.cluster else reachable(env_kwargs(args)),
            cluster=cluster_config(args),
            n_envs=args.n_envs,
            plays=args.plays if args.plays is not None else 3000,
            seed=args.seed,
            session=args.session or f"{algo}-{run_dir.name}",
            buffer=args.buffer,
            buffer_size=args.buffer_size,
            learning_starts=args.learning_starts,
            checkpoint_every=args.checkpoint_every,
            save_buffer=not args.no_save_buffer,
            # None: the case's (agent.cases), resolved by TrainConfig and recorded in run.json
            learning_rate=args.lr,
            gamma=args.gamma,
            batch_size=args.batch_size,
            tau=args.tau,
            sac_ent_coef=args.ent_coef,
            device=args.device,
            progress_bar=not args.no_progress,
        )
    try:
        result = train(cfg, resume=args.resume)
    except FileExistsError as exc:
        raise SystemExit(f"deepbuilder train: {exc} (--resume continues it)") from None
    again = f"deepbuilder train --resume --run-dir {run_dir}"
    if result.get("budget_reached"):
        print(f"{run_dir} already has {result['plays']} plays, its budget: nothing to train. To train on, raise the "
              f"budget: {again} --plays {result['plays'] + 1000}")
        return 0
    if result.get("interrupted"):
        print(f"interrupted at play {result['plays']} (checkpoint saved); resume with: {again}")
        return 130
    print(json.dumps(result))
    return 0


def cmd_precollect(args: argparse.Namespace) -> int:
    import torch

    from agent.precollect import collect_random
    from agent.vec import make_vec_env

    torch.set_num_threads(1)
    out = Path(args.out)
    venv = make_vec_env(args.env, args.n_envs, reachable(env_kwargs(args)), session=args.session, seed=args.seed)
    try:
        data, figures = collect_random(
            venv, args.plays, seed=args.seed, plays_csv=out.with_suffix(".plays.csv"), progress=not args.no_progress,
            case=cases.case_of(args.env),
        )
    finally:
        venv.close()
    path = data.save(out, meta={"env": args.env, **figures})
    print(json.dumps({"out": str(path), **figures}))
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from agent.evaluate import evaluate, load_policy

    model = None if args.random else load_policy(args.model, algo=args.algo, backend=args.backend)
    run_json = Path(args.model) / "run.json" if args.model else None
    if run_json is not None and run_json.exists() and not args.env_given:  # the run's own env
        run = json.loads(run_json.read_text())
        env_id, kwargs = run["env_id"], reachable(run["env_kwargs"])
    else:
        env_id, kwargs = args.env, reachable(env_kwargs(args))
    result = evaluate(model, env_id, kwargs, episodes=args.episodes, seed=args.seed, deterministic=not args.stochastic,
                      renders=args.renders, render_size=(args.render_size[0], args.render_size[1]))
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))
    print(json.dumps(result["summary"]))
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from agent.reproduce import ReproduceConfig, reproduce, write_report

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
    cfg = ReproduceConfig(
        out=args.out or f"runs/reproduce-{args.case}", seeds=args.seeds, first_seed=args.first_seed,
        algos=list(args.algos), backend=args.backend, plays=args.plays,
        precollect_plays=case.precollect_plays if args.precollect is None else args.precollect,
        eval_every=args.eval_every, eval_episodes=args.eval_episodes, random_episodes=args.random_episodes,
        env_id=args.env,
        env_kwargs=reachable(env_kwargs(args)) if args.env != case.local_env or config or args.reward or args.action
        else {},
        jobs=args.jobs,
        buffer_per_seed=args.buffer_per_seed,
        sac_ent_coef=args.ent_coef,
        select_episodes=args.select_episodes,
        learning_rate=args.lr,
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="deepbuilder", description=__doc__.split("\n")[0], formatter_class=Formatter)
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")
    sub = parser.add_subparsers(dest="cmd", required=True)

    from agent.cluster.cli import add_cluster_command, add_train_cluster_args
    from agent.learners import ALGOS_OF, ALL_ALGOS, BACKENDS

    t = sub.add_parser("train", help="train SAC or TD3 (paper defaults), or TQC / CrossQ with --backend sbx",
                       formatter_class=Formatter)
    offered = "; ".join(f"{b}: {', '.join(a)}" for b, a in ALGOS_OF.items())
    t.add_argument("--algo", choices=ALL_ALGOS, default=None, help=f"the algorithm (default: sac; {offered})")
    t.add_argument(
        "--backend", choices=BACKENDS, default=None,
        help="learner: sb3 (stable-baselines3, PyTorch; the default) or sbx (sbx-rl, JAX: faster updates)",
    )
    t.add_argument("--run-dir", default="runs/sac", help="the run's folder (run.json, plays.csv, logs, checkpoint)")
    t.add_argument("--plays", type=int, default=None, help="total plays (episodes: 20 drops in case a, 30 prints in "
                   "case b) of the run, counting those before a resume (default: 3000)")
    t.add_argument("--n-envs", type=int, default=1, help="parallel sessions (one instance each)")
    t.add_argument("--buffer", default=None, help="pre-collected transitions (.npz from precollect) to start from")
    t.add_argument("--buffer-size", type=int, default=None, help="replay buffer capacity (default: every transition "
                   "of the run)")
    t.add_argument("--learning-starts", type=int, default=None, help="actions before the first update (default: 0 "
                   "with --buffer, else 100)")
    t.add_argument("--checkpoint-every", type=int, default=50, help="plays between checkpoints")
    t.add_argument("--no-save-buffer", action="store_true", help="checkpoint the model only, not the replay buffer")
    t.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its checkpoint")
    t.add_argument("--session", default=None, help="session name on the manager (default: ALGO-RUNDIRNAME)")
    t.add_argument("--seed", type=int, default=0, help="seeds the learner, the envs and the planner")
    def case_default(setting: str) -> str:
        return f"(default: the case's, the paper's: {cases.default_text(setting)}; a resume keeps run.json's)"

    t.add_argument("--lr", type=float, default=None, help="Adam learning rate of every network "
                   + case_default("learning_rate"))
    t.add_argument("--gamma", type=float, default=None, help="discount " + case_default("gamma"))
    t.add_argument("--batch-size", type=int, default=None, help="minibatch size " + case_default("batch_size"))
    t.add_argument("--tau", type=float, default=None, help="target network update rate " + case_default("tau"))
    t.add_argument("--ent-coef", default="auto", help="SAC/TQC/CrossQ entropy coefficient: auto (learned from 1.0; "
                   "the paper's), auto_0.1 (learned from 0.1) or a fixed number")
    t.add_argument("--device", default="cpu", help="torch device of the sb3 backend")
    t.add_argument("--no-progress", action="store_true", help="no progress bar of plays")
    _env_args(t)
    add_train_cluster_args(t)
    t.set_defaults(fn=cmd_train)

    c = sub.add_parser("precollect", help="random plays into a replay buffer on disk", formatter_class=Formatter)
    c.add_argument("--plays", type=int, default=1000, help="random plays (the paper: 1000 in case a; 100k actions, "
                   "about 3334 plays of 30, in case b)")
    c.add_argument("--n-envs", type=int, default=2, help="parallel sessions")
    c.add_argument("--out", default="data/random_plays.npz", help="the .npz to write (plays.csv beside it)")
    c.add_argument("--session", default="precollect", help="session name prefix on the manager")
    c.add_argument("--seed", type=int, default=0, help="seeds the actions and the envs")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    _env_args(c)
    c.set_defaults(fn=cmd_precollect)

    e = sub.add_parser("eval", help="M deterministic episodes: stacks (case a) or printed segments (case b)",
                       formatter_class=Formatter)
    e.add_argument("model", nargs="?", default=None, help="run folder or model.zip")
    e.add_argument("--algo", choices=ALL_ALGOS, default=None, help="for a bare model.zip (a run folder's run.json "
                   "says it)")
    e.add_argument("--backend", choices=BACKENDS, default=None, help="for a bare model.zip (default: sb3)")
    e.add_argument("--episodes", type=int, default=10, help="episodes (20 drops in case a, 30 prints in case b)")
    e.add_argument("--seed", type=int, default=1000, help="the first episode's seed (then +1 per episode)")
    e.add_argument("--random", action="store_true", help="random actions (baseline)")
    e.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    e.add_argument("--out", default=None, help="write per-episode results as JSON")
    e.add_argument("--renders", default=None, metavar="DIR", help="a screenshot PNG of every episode's final "
                   "structure in DIR (episode_<k>.png), and in case b its state mesh with the tool paths as GLB "
                   "(episode_<k>.glb; in-process runs only: the manager's images route serves PNGs)")
    e.add_argument("--render-size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"),
                   help="the screenshots' width and height in pixels")
    _env_args(e)
    e.set_defaults(fn=cmd_eval)

    r = sub.add_parser(
        "reproduce", help="a case's learning evidence end to end: seeds x algorithms, evaluations, report",
        description="A case as the paper ran it, over several seeds: random plays (case a: 1000; case b: 3334 "
        "plays of 30 prints, the paper's 100k actions), then per seed SAC and TD3 for 3000 plays each from them, "
        "an evaluation of 20 deterministic episodes on held-out seeds every 250 plays, the random policy and a "
        "constant action on the same seeds, and a report (median and IQM with 95 % bootstrap intervals, the "
        "distribution of the score -- case a: final stack in blocks, case b: segments printed -- and collisions) "
        "with a learning-curve PNG. Resumable: run the same command again to continue, or with more --seeds to "
        "extend the plan. How long on the 2-core machine (bench/RESULTS.md): case a, a 3000-play SAC run ~50 min "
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
    r.add_argument("--select-episodes", type=int, default=0,
                   help="checkpoint selection: at every evaluation also this many episodes on validation seeds; "
                   "best.json names the model best on them (kept in snapshots/), and the report adds its held-out "
                   "score (0: none)")
    r.add_argument("--lr", type=float, default=None, help="Adam learning rate of every network (default: the case's, "
                   "3e-4)")
    r.add_argument("--buffer-per-seed", action="store_true",
                   help="pre-collect the random plays once per seed (default: one set for every run, as the paper)")
    r.add_argument("--out", default=None, help="the plan's folder (default: runs/reproduce-<case>)")
    r.add_argument("--report-only", action="store_true", help="write the report of what is there, run nothing")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    _env_args(r, default_env=LOCAL_ENV, case_option=False)
    r.set_defaults(fn=cmd_reproduce)

    pl = sub.add_parser("plot", help="learning curves PNG, runs side by side", formatter_class=Formatter)
    pl.add_argument("runs", nargs="+", help="LABEL=RUN_DIR (or plays.csv)")
    pl.add_argument("--out", default="runs/curves.png", help="the PNG to write")
    pl.add_argument("--window", type=int, default=50, help="plays in the rolling mean")
    pl.set_defaults(fn=cmd_plot)

    from agent import cli_cae, cli_execute  # they use Formatter: imported once this module is loaded

    cli_cae.add_parser(sub)
    cli_execute.add_parser(sub)
    add_cluster_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if hasattr(args, "env"):  # the subcommands with an environment group
        args.env_given = args.env is not None or args.local or getattr(args, "case_study", None) is not None
        args.env_explicit = args.env is not None
        args.env = resolve_env(args.env, getattr(args, "case_study", None), args.local, args.default_env)
        args.env_resolved = True
    configure_logging(args.log_level)
    if args.cmd == "eval" and not args.random and args.model is None:
        raise SystemExit("expected a run folder or model.zip to evaluate (or --random)")
    from agent.errors import InvalidAction, WorkerFault

    try:
        return int(args.fn(args))
    except KeyboardInterrupt:  # before training began (during start-up): nothing to keep
        print(f"deepbuilder {args.cmd}: interrupted", file=sys.stderr)
        return 130
    except (WorkerFault, InvalidAction) as exc:
        raise SystemExit(f"deepbuilder {args.cmd}: {exc}") from None
    except (EOFError, BrokenPipeError, ConnectionResetError) as exc:
        # a sub-env process ended (its own message is above): SB3's SubprocVecEnv then reads EOF
        raise SystemExit(f"deepbuilder {args.cmd}: a session's process ended ({exc!r}); see its message above"
                         ) from None


if __name__ == "__main__":
    raise SystemExit(main())
