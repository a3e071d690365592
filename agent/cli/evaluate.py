"""``deepbuilder eval``: deterministic episodes of a run, a model or random actions on held-out seeds."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import Any

from agent import cases
from agent.cli.common import Formatter, UsageError, default_manager_url, env_args, env_kwargs, reachable


def run_json_of(model: Path) -> Path | None:
    """The ``run.json`` of a run folder, or of a model inside one (``checkpoint/model.zip``,
    ``snapshots/play_<n>.zip``: the run folder is two levels up); ``None`` for a model outside any run."""
    for folder in (model, model.parent, model.parent.parent) if model.is_file() else (model,):
        if (folder / "run.json").is_file():
            return folder / "run.json"
    return None


#: env options a run's run.json already fixes: ``eval`` of a run refuses them (flag, whether it was given)
_RUN_FIXED: tuple[tuple[str, Any], ...] = (
    ("--env", lambda a: a.env_explicit),
    ("--config", lambda a: json.loads(a.config) != {} if a.config.strip().startswith("{") else True),
    ("--action", lambda a: a.action is not None),
    ("--observe", lambda a: a.observe is not None),
    ("--straight-down", lambda a: bool(a.straight_down)),
    ("--reward", lambda a: a.reward is not None),
    ("--obs-noise", lambda a: a.obs_noise is not None),
    ("--screenshots", lambda a: a.screenshots),
    ("--scene-target", lambda a: a.scene_target is not None),
    ("--algo", lambda a: a.algo is not None),
    ("--backend", lambda a: a.backend is not None),
)


def run_env(args: argparse.Namespace, run_json: Path) -> tuple[str, dict[str, Any]]:
    """The env of a run's evaluation: its run.json's id and kwargs (case, config, action, observation, reward),
    with what may change between training and evaluation: ``--manager-url`` (else ``$DEEPBUILDER_MANAGER_URL``,
    else the run's), ``--token`` and ``--local``. Options that would change the run's env are refused."""
    from agent.envs import ENVS

    given = [flag for flag, was_given in _RUN_FIXED if was_given(args)]
    if given:
        raise UsageError(f"expected no {', '.join(given)} with the run {run_json.parent} (its run.json fixes the "
                         "env, config, reward and learner), got them; evaluate a bare model.zip outside a run "
                         "folder to choose them, or leave them out (--manager-url, --local, --episodes, --seed, "
                         "--renders apply)")
    try:
        run = json.loads(run_json.read_text())
        env_id, kwargs = str(run["env_id"]), dict(run.get("env_kwargs", {}))
    except (OSError, ValueError, KeyError) as exc:
        raise UsageError(f"expected a run.json with env_id and env_kwargs in {run_json}, got {exc!r}") from None
    case = cases.case_of(env_id)
    if args.case_study is not None and args.case_study != case.name:
        raise UsageError(f"expected --case {case.name} (or none) for the run {run_json.parent}, a case {case.name} "
                         f"run, got --case {args.case_study}")
    if args.local:
        env_id = case.local_env
        kwargs.pop("manager_url", None)
        kwargs.pop("token", None)
    elif {e.id: e for e in ENVS}[env_id].needs_manager:
        kwargs["manager_url"] = (args.manager_url or os.environ.get("DEEPBUILDER_MANAGER_URL")
                                 or kwargs.get("manager_url") or default_manager_url())
        token = args.token or os.environ.get("DEEPBUILDER_TOKEN")
        if token:
            kwargs["token"] = token
    return env_id, reachable(kwargs)


def cmd_eval(args: argparse.Namespace) -> int:
    from agent.evaluate import evaluate, load_policy

    model_path = Path(args.model) if args.model else None
    if model_path is not None and not model_path.exists():
        raise UsageError(f"expected a run folder or model.zip to evaluate, got {model_path} (no such file or "
                         "folder); train one with `deepbuilder train --run-dir DIR`, or check the path")
    run_json = run_json_of(model_path) if model_path is not None else None
    if model_path is not None and model_path.is_dir() and run_json is None:
        raise UsageError(f"expected a run folder (with run.json) or a model.zip, got the folder {model_path} "
                         "without run.json")
    if run_json is not None:  # the run's own env, whichever of its models is evaluated
        env_id, kwargs = run_env(args, run_json)
    else:
        env_id, kwargs = args.env, reachable(env_kwargs(args))
    model = None
    if not args.random and model_path is not None:
        try:
            model = load_policy(model_path, algo=args.algo, backend=args.backend)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    result = evaluate(model, env_id, kwargs, episodes=args.episodes, seed=args.seed, deterministic=not args.stochastic,
                      renders=args.renders, render_size=(args.render_size[0], args.render_size[1]))
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2))
    print(json.dumps(result["summary"]))
    return 0


def add_parser(sub: Any) -> None:
    """Register ``eval``."""
    from agent.learners import ALL_ALGOS, BACKENDS

    e = sub.add_parser("eval", help="M deterministic episodes: stacks (case a) or printed segments (case b)",
                       formatter_class=Formatter)
    e.add_argument("model", nargs="?", default=None, help="run folder, or a model.zip (one inside a run folder, "
                   "e.g. RUN/snapshots/play_100.zip, is evaluated on its run's env: run.json's case, config, action, "
                   "observation and reward)")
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
                   "(episode_<k>.glb); in-process and through the manager alike")
    e.add_argument("--render-size", type=int, nargs=2, default=(640, 480), metavar=("W", "H"),
                   help="the screenshots' width and height in pixels")
    env_args(e)
    e.set_defaults(fn=cmd_eval)
