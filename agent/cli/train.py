"""``deepbuilder train`` and ``deepbuilder precollect``: learning runs and the random plays they may start from."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, cast

from agent import cases
from agent.cli.cluster import add_train_cluster_args, cluster_config, join_cluster
from agent.cli.common import (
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


def cmd_train(args: argparse.Namespace) -> int:
    import signal

    from agent import learners
    from agent.learners import Backend
    from agent.train import Algo, TrainConfig, train

    # a shell without job control starts `deepbuilder train &` with SIGINT ignored, and Python keeps an ignored
    # SIGINT: then `kill -INT` (or a supervisor's Ctrl-C) would not checkpoint the run. Training always takes it.
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)

    run_dir = Path(args.run_dir)
    if args.resume:
        if not (run_dir / "run.json").is_file():
            what = "no such folder" if not run_dir.exists() else "no run.json in it"
            raise UsageError(f"expected a run folder with run.json and checkpoint/ to resume, got --run-dir {run_dir} "
                             f"({what}); check the path, or start a new run without --resume")
        try:
            cfg = TrainConfig.load(run_dir / "run.json")  # the folder given is the run, even a copied one
        except (ValueError, TypeError) as exc:
            raise UsageError(f"expected a readable run.json in {run_dir}, got {exc}") from None
        for name in ("backend", "algo"):
            given = getattr(args, name)
            if given is not None and given != getattr(cfg, name):
                raise SystemExit(
                    f"expected --{name} {getattr(cfg, name)} (or none) to resume {run_dir}, got --{name} {given}"
                )
        for flag, name in (("lr", "learning_rate"), ("gamma", "gamma"), ("batch_size", "batch_size"), ("tau", "tau"),
                           ("mean_reg", "sac_mean_reg"), ("n_step", "n_step"),
                           ("n_critics", "n_critics"),
                           ("gradient_steps_per_action", "sac_gradient_steps_per_action")):
            given = getattr(args, flag)
            if given is not None and given != getattr(cfg, name):
                raise SystemExit(f"expected --{flag.replace('_', '-')} {getattr(cfg, name)} (or none) to resume "
                                 f"{run_dir}: a resumed run keeps run.json's settings, got {given}")
        for what, pairs_of, kept in (("critic", critic_relative, cfg.sac_critic_relative),
                                     ("actor", actor_relative, cfg.sac_actor_relative)):
            given = getattr(args, f"{what}_relative")
            if given and pairs_of(args, cfg.backend, cfg.algo, cfg.env_id, cfg.env_kwargs) != kept:
                raise SystemExit(f"expected --{what}-relative to give {kept} (or none) to resume {run_dir}: a "
                                 f"resumed run keeps run.json's settings, got {given}")
        if args.demo_bc is not None and args.demo_bc != cfg.demo_bc:
            raise SystemExit(f"expected --demo-bc {cfg.demo_bc} (or none) to resume {run_dir}: a resumed run keeps "
                             f"run.json's settings, got {args.demo_bc}")
        for flag, name, them in (("goal_lack_map", "goal_lack_map", "it"), ("goal_anchor", "goal_anchor", "it"),
                                 ("goal_features", "goal_features", "them"),
                                 ("mean_reg_offset", "sac_mean_reg_offset", "it"),
                                 ("critic_layer_norm", "sac_critic_layer_norm", "it")):
            if getattr(args, flag) and not getattr(cfg, name):
                raise SystemExit(f"expected no --{flag.replace('_', '-')} to resume {run_dir} (trained without "
                                 f"{them}): a resumed run keeps run.json's settings")
        if args.plays is not None:
            cfg.plays = args.plays
        cfg.progress_bar = not args.no_progress
        if cfg.cluster:
            join_cluster(str(cfg.cluster.get("address", "auto")))
        else:
            reachable(cfg.env_kwargs)
    else:
        if args.cluster:
            cluster_config(args)  # its option checks first
            join_cluster(args.cluster)
        algo, backend = args.algo or "sac", args.backend or "sb3"
        try:
            learners.check(backend, algo)
            learners.check_mean_reg(backend, algo, args.mean_reg or 0.0)
            if args.goal_features:
                learners.check_goal_features(backend, algo, args.env)
            if args.goal_lack_map and not args.goal_features:
                raise ValueError("expected --goal-lack-map with --goal-features, got it alone")
            if args.goal_anchor and not (args.goal_features and algo == "sac"):
                raise ValueError(f"expected --goal-anchor with --goal-features and --algo sac, got it with "
                                 f"--algo {algo}{'' if args.goal_features else ' and no --goal-features'}")
            if args.demo_bc is not None:
                learners.check_demo_bc(backend, algo, args.demo_bc, args.buffer)
        except ValueError as exc:
            raise UsageError(f"deepbuilder train: {exc}") from None
        check_buffer(args)
        check_replay_ratio(args.gradient_steps_per_action)
        pairs = critic_relative(args, backend, algo, args.env, env_kwargs(args))
        actor_pairs = actor_relative(args, backend, algo, args.env, env_kwargs(args))
        sac_options(args, actor_pairs, backend, algo, goal_env="Goal" in str(args.env))
        kwargs = goal_kwargs(args, env_kwargs(args) if args.cluster else reachable(env_kwargs(args)))
        cfg = TrainConfig(
            algo=cast(Algo, algo),
            backend=cast(Backend, backend),
            run_dir=str(run_dir),
            env_id=args.env,
            env_kwargs=kwargs,
            cluster=cluster_config(args),
            her=args.her,
            goal_features=args.goal_features,
            goal_lack_map=args.goal_lack_map,
            goal_anchor=args.goal_anchor,
            demo_bc=args.demo_bc or 0.0,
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
            sac_target_entropy_per_dim=args.target_entropy,
            sac_mean_reg=args.mean_reg or 0.0,
            sac_critic_relative=pairs,
            sac_actor_relative=actor_pairs,
            sac_mean_reg_offset=args.mean_reg_offset,
            sac_critic_layer_norm=args.critic_layer_norm,
            n_step=args.n_step or 1,
            n_critics=args.n_critics or 2,
            sac_gradient_steps_per_action=args.gradient_steps_per_action,
            device=args.device,
            progress_bar=not args.no_progress,
        )
    existed = run_dir.exists()
    try:
        result = train(cfg, resume=args.resume)
    except FileExistsError as exc:
        raise SystemExit(f"deepbuilder train: {exc} (--resume continues it)") from None
    except BaseException:
        if not existed and run_dir.is_dir() and not any(run_dir.iterdir()):
            run_dir.rmdir()  # a run that failed before its first file leaves no empty folder behind
        raise
    again = f"deepbuilder train --resume --run-dir {run_dir}"
    if result.get("budget_reached"):
        print(f"{run_dir} already has {result['plays']} plays, its budget: nothing to train. To train on, raise the "
              f"budget: {again} --plays {result['plays'] + 1000}")
        return 0
    if result.get("interrupted"):
        print(f"interrupted at play {result['plays']} (checkpoint saved); resume with: {again}")
        return 130
    if result.get("stopped"):
        print(f"stopped at play {result['plays']}: {result['stopped']} (checkpoint saved); once the cluster has free "
              f"slots again (a node back, or --node-max-instances higher), resume with: {again}")
        return 75
    print(json.dumps(result))
    return 0


def check_buffer(args: argparse.Namespace) -> None:
    """A :class:`UsageError` for a ``--buffer`` that is not a file, or a goal env's episodes (``precollect
    --planner``) given to a flat env or to more than one env."""
    if args.buffer is None:
        return
    from agent.demos import is_episodes_file

    path = Path(args.buffer)
    if not path.is_file():
        raise UsageError(f"expected --buffer to name an .npz written by deepbuilder precollect, got {path} (no such "
                         "file)")
    if is_episodes_file(path):
        if "Goal" not in str(args.env):
            raise UsageError(f"expected a goal env (--env deepbuilder/PrintingGoalLocal-v0 ...) with --buffer {path} "
                             f"(a goal env's planned episodes), got --env {args.env}")
        if args.n_envs != 1:
            raise UsageError(f"expected --n-envs 1 with --buffer {path} (whole episodes go into one env's buffer), "
                             f"got --n-envs {args.n_envs}")


def goal_kwargs(args: argparse.Namespace, kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with ``--briefs`` and ``--goal-reward``; a :class:`UsageError` for ``--her``, ``--briefs`` or
    ``--goal-reward`` without a goal env."""
    goal_ids = "deepbuilder/PrintingGoal-v0, deepbuilder/BlockStackingGoal-v0 or their Local ids"
    for option, given in (("--her", args.her), ("--goal-reward", args.goal_reward is not None)):
        if given and "Goal" not in str(args.env):
            raise UsageError(f"expected a goal env with {option} (--env {goal_ids}), got --env {args.env}")
    if args.briefs is not None and "PrintingGoal" not in str(args.env):
        raise UsageError(f"expected a goal env with --briefs (--env deepbuilder/PrintingGoal-v0 or "
                         f"deepbuilder/PrintingGoalLocal-v0), got --env {args.env}")
    if args.briefs is not None:
        from agent.briefs import BriefError, select

        try:
            select(args.briefs)
        except BriefError as exc:
            raise UsageError(f"--briefs: {exc}") from None
        kwargs["briefs"] = args.briefs
    if args.goal_reward is not None:
        kwargs["goal_reward"] = args.goal_reward
    return kwargs


def cmd_precollect(args: argparse.Namespace) -> int:
    import torch

    from agent.precollect import collect_random
    from agent.vec import make_vec_env

    torch.set_num_threads(1)
    out = Path(args.out)
    if args.planner:
        return precollect_planned(args, out)
    if args.briefs is not None or args.goal_reward is not None or args.successful_only:
        raise UsageError("expected --briefs, --goal-reward and --successful-only with --planner (random plays take "
                         "a goal env's own briefs), got them without it")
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


def precollect_planned(args: argparse.Namespace, out: Path) -> int:
    """``precollect --planner``: the planner's plays of a goal env's briefs as whole episodes (:mod:`agent.demos`)."""
    import gymnasium as gym

    import agent.envs  # noqa: F401  (the ids)
    from agent.demos import collect_planner
    from agent.goal_baselines import HELD_OUT_SEED

    if "PrintingGoal" not in str(args.env):
        raise UsageError(f"expected a printing goal env with --planner (--env deepbuilder/PrintingGoalLocal-v0 or "
                         f"deepbuilder/PrintingGoal-v0), got --env {args.env}")
    if args.plays < 1:
        raise UsageError(f"expected --plays 1 or more, got {args.plays}")
    seeds = range(args.seed, args.seed + args.plays)
    if seeds.start < HELD_OUT_SEED + 10_000 and seeds.stop > HELD_OUT_SEED:
        raise UsageError(f"expected planned plays off the held-out seeds ({HELD_OUT_SEED}-{HELD_OUT_SEED + 9_999}, "
                         f"where learners are evaluated), got seeds {seeds.start}-{seeds.stop - 1}: choose another "
                         "--seed (e.g. 200000)")
    kwargs = goal_kwargs(args, reachable(env_kwargs(args)))
    kwargs.setdefault("session", args.session)
    env = gym.make(args.env, **kwargs)
    try:
        data, figures = collect_planner(env, list(seeds), successful_only=args.successful_only,
                                        restarts=args.planner_restarts, seed=args.seed)
    finally:
        env.close()
    path = data.save(out, meta={"env": args.env, "env_kwargs": {k: v for k, v in kwargs.items() if k != "token"},
                                "seeds": [seeds.start, seeds.stop - 1], **figures})
    print(json.dumps({"out": str(path), **figures}))
    return 0


def add_parser(sub: Any) -> None:
    """Register ``train`` and ``precollect``."""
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
                   "case b) of the run, counting those before a resume (default: 3000, the paper's: hours; --plays 20 "
                   "tries it in a few minutes)")
    t.add_argument("--n-envs", type=int, default=1, help="parallel sessions (one instance each)")
    t.add_argument("--buffer", default=None, help="pre-collected transitions (.npz from precollect) to start from; "
                   "on a goal env the planner's episodes (precollect --planner), relabelled by --her like the "
                   "learner's own plays")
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
    add_target_entropy(t)
    add_replay_ratio(t)
    add_plan(t)
    add_mean_reg(t)
    add_critic_relative(t)
    add_actor_relative(t)
    t.add_argument("--device", default="cpu", help="torch device of the sb3 backend")
    t.add_argument("--her", action="store_true", help="Hindsight Experience Replay (SB3's HerReplayBuffer, future "
                   "goals, 4 per transition) on a goal env (--env deepbuilder/PrintingGoal-v0, "
                   "deepbuilder/BlockStackingGoal-v0 or their Local ids)")
    t.add_argument("--goal-features", action="store_true", help="a printing goal env's learner (sb3 SAC or TD3) "
                   "that reads the goal maps where it acts: the actor and the critic get where the goal still lacks "
                   "height (its centroid, total, largest), the critic the lack under the action's x, y and the "
                   "distance to the nearest lacking cell (agent.goal_features; computed from the relabelled goal "
                   "with --her)")
    t.add_argument("--demo-bc", type=float, default=None, metavar="COEF", help="sb3 SAC with --buffer a goal env's "
                   "planned episodes (precollect --planner): the actor also clones them where its critic rates them "
                   "above its own action (Nair et al.'s Q-filter), by COEF (e.g. 1.0)")
    t.add_argument("--goal-lack-map", action="store_true", help="with --goal-features: the networks get the lack "
                   "(max(desired - achieved, 0) on the required cells) cell by cell too")
    t.add_argument("--goal-anchor", action="store_true", help="with --goal-features and sb3 SAC: the actor acts in "
                   "the goal's frame, its print's x, y an offset from where the goal still lacks height "
                   "(agent.goal_anchor), so that an aim learnt on one placement carries to another")
    t.add_argument("--briefs", default=None, help="a goal env's briefs: library names, families, splits or "
                   "split:family, comma-separated (e.g. train:column,train:canopy) (default: the env's, train:column)")
    t.add_argument("--goal-reward", choices=("dense", "sparse"), default=None, help="a goal env's reward: dense "
                   "(minus the distance to the goal) or sparse (0 when met, else -1: what HER is made for) (default: "
                   "the env's: printing dense, block stacking sparse)")
    t.add_argument("--no-progress", action="store_true", help="no progress bar of plays")
    env_args(t)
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
    c.add_argument("--planner", action="store_true", help="a printing goal env's plays planned with the simulation as "
                   "the model (agent.planner) instead of random ones, kept as whole episodes for --her; the plays "
                   "reset with seeds --seed, --seed + 1, ... (off the held-out seeds from 100000)")
    c.add_argument("--successful-only", action="store_true", help="with --planner: keep only the plays that built "
                   "their brief")
    c.add_argument("--planner-restarts", type=int, default=2, help="with --planner: plans again from the reset while "
                   "a plan fails")
    c.add_argument("--briefs", default=None, help="with --planner: the goal env's briefs (as train --briefs)")
    c.add_argument("--goal-reward", choices=("sparse", "dense"), default=None, help="with --planner: the goal env's "
                   "reward (as train --goal-reward; the learner's must be the same)")
    env_args(c)
    c.set_defaults(fn=cmd_precollect, her=False)
