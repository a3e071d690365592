"""``deepbuilder design BRIEF --out DIR``: from a designer's brief to a checked robot program (issue 35).

The brief (a JSON file, a JSON object or a library name: :mod:`agent.briefs`) is built in the goal env
(in-process, or on the instance manager with ``--manager-url``) by the planner on the true model (``--planner
cem``, the default), the scripted policy of its family (``--planner scripted``) or a trained policy (``--model
RUN``); ``--instances N`` spreads the planner's trials over N scenes (on the manager, in parallel) for the
same plan. Into ``DIR`` go ``plan.json`` (the brief, the goal drawn, the seed, the actions, the exact check, the
segments, the simulated actions spent), ``toolpaths.json`` (every segment's tool path with its way points),
``structure.png``, ``structure.glb`` and ``structure.3dm``, and the robot program: ``run.json`` +
``program.json``, which ``deepbuilder execute DIR --dry-run --seed SEED`` runs like a trained run. The design
runs that dry run itself (``execute/record.json``; ``--no-execute`` skips it) and says whether the program
built the same structure. Exit 0 when the brief is met, 1 when it is not (everything is written either way), 2 for
a bad brief or option.
"""

from __future__ import annotations

import argparse
import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

from agent.cli.common import Formatter, UsageError, json_object, require_manager


def cmd_design(args: argparse.Namespace) -> int:
    from agent.briefs import BriefError, load

    try:
        brief = load(args.brief)
    except BriefError as exc:
        raise UsageError(str(exc)) from None
    config = json_object(args.config, "--config")
    if args.instances < 1:
        raise UsageError(f"expected --instances 1 or more, got {args.instances}")
    out = Path(args.out)
    if (out / "plan.json").exists() and not args.force:
        raise UsageError(f"expected an output folder without a design, got {out} with plan.json; choose another "
                         f"--out or add --force")
    if args.model is not None and not (Path(args.model) / "run.json").is_file() and not Path(args.model).is_file():
        raise UsageError(f"expected --model a deepbuilder train run folder or model.zip, got {args.model}")
    for flag in ("resample_on_fail", "step_on_fail", "critic_select"):
        if getattr(args, flag) and args.model is None:
            raise UsageError(f"expected --{flag.replace('_', '-')} with --model (a trained policy), got it with the "
                             f"planner")
    if args.resample_on_fail and args.step_on_fail:
        raise UsageError("expected one retry, --resample-on-fail or --step-on-fail, got both")
    if args.manager_url:
        require_manager(args.manager_url)
    import gymnasium as gym

    import agent.envs  # noqa: F401  (registration)
    from agent.envs.goal_printing import PrintingGoalEnv

    out.mkdir(parents=True, exist_ok=True)
    kwargs: dict[str, Any] = {"briefs": [brief], "config": config, "obs_noise_std": 0.0}
    if args.manager_url:
        env_id = "deepbuilder/PrintingGoal-v0"
        kwargs.update(manager_url=args.manager_url, session=f"design-{out.name}")
    else:
        env_id = "deepbuilder/PrintingGoalLocal-v0"
        kwargs["session_dir"] = str(out / "scene")
    try:
        env: PrintingGoalEnv = gym.make(env_id, **kwargs).unwrapped  # type: ignore[assignment]
    except ValueError as exc:
        raise UsageError(f"expected a brief and --config the goal env takes, got: {exc}") from None
    helpers: list[PrintingGoalEnv] = []
    try:
        for k in range(2, (args.instances if args.model is None and args.planner == "cem" else 1) + 1):
            more = {**kwargs, "session": f"{kwargs['session']}-{k}"} if args.manager_url else \
                {key: v for key, v in kwargs.items() if key != "session_dir"}  # a temporary folder of its own
            helpers.append(gym.make(env_id, **more).unwrapped)  # type: ignore[arg-type]
        actions, simulated, info = _build(env, args, helpers)
        plan = _record(env, out, brief, args, actions, simulated, info)
    finally:
        for h in helpers:
            h.close()
        env.close()
    from agent.briefs.program import write_program

    write_program(out, env_id="deepbuilder/PrintingLocal-v0", config=env.scene_cfg.model_dump(mode="json",
                  exclude_defaults=True), seed=args.seed, actions=actions, brief=plan["goal"])
    command = f"deepbuilder execute {out} --dry-run --seed {args.seed} --out {out / 'execute'}"
    plan["program"] = {"run_dir": str(out), "dry_run": command}
    if not args.no_execute and actions:
        plan["execute"] = _dry_run(out, args.seed, plan)
    (out / "plan.json").write_text(json.dumps(plan, indent=2))
    check = plan["check"]
    print(json.dumps({"out": str(out), "brief": brief.name, "met": check["success"], "distance": check["distance"],
                      "actions": len(actions), "segments": plan["segments_printed"], "simulated": simulated,
                      "execute": plan.get("execute", {}).get("state"), "dry_run": command}))
    return 0 if check["success"] else 1


def _build(env: Any, args: argparse.Namespace, helpers: list[Any]) -> tuple[list[list[float]], int, dict[str, Any]]:
    """The actions that build the brief, the simulated actions spent, the last step's info; ``helpers``: the
    planner's further instances (``--instances``)."""
    import numpy as np

    if args.model is None and args.planner == "cem":
        from agent.planner import CemPlanner

        with CemPlanner(env, population=args.population, iterations=args.iterations, seed=args.seed,
                        helpers=helpers) as planner:
            result = planner.plan(args.seed)
        return result.actions, result.simulated, result.info
    from agent.baselines import ModelPolicy, Policy
    from agent.goal_baselines import BriefOracle

    policy: Policy
    if args.model is not None:
        from agent.evaluate import load_policy

        if args.resample_on_fail:
            import torch

            torch.manual_seed(args.seed)  # the sampled retries replay with the seed
        model = load_policy(args.model)
        if args.critic_select:
            from agent.critic_select import CriticSelect

            try:
                model = CriticSelect(model, seed=args.seed)
            except TypeError as exc:
                raise UsageError(f"deepbuilder design: {exc}") from None
        policy = ModelPolicy(model, resample_on_fail=args.resample_on_fail)
        if args.step_on_fail:
            from agent.baselines import StepOnFail

            policy = StepOnFail(policy)
    else:
        policy = BriefOracle(env.scene_cfg)
    obs, info = env.reset(seed=args.seed)
    policy.reset(obs, info)
    actions: list[list[float]] = []
    done = False
    while not done:
        a = np.asarray(policy.act(obs), dtype=np.float32)
        actions.append([round(float(v), 6) for v in a])
        obs, _, terminated, truncated, info = env.step(np.asarray(actions[-1], dtype=np.float32))
        policy.after(info)
        done = terminated or truncated
    return actions, len(actions), info


def _record(env: Any, out: Path, brief: Any, args: argparse.Namespace, actions: list[list[float]], simulated: int,
            info: dict[str, Any]) -> dict[str, Any]:
    """plan.json's content; the tool paths, the picture and the exports written into ``out``."""
    backend = env.backend
    check = env.check_now(info)
    state = backend.call("state", {})
    paths = [backend.call("toolpath", {"index": i}) for i in range(len(state["segments"]))]
    (out / "toolpaths.json").write_text(json.dumps(paths))
    files: dict[str, str] = {}
    shot = backend.call("screenshot", {"width": 640, "height": 480, "arm": "home"})["file"]
    names = {shot: "structure.png"}
    if state["segments"] or state["blocks"]:
        for fmt in ("glb", "3dm"):
            names[backend.call("export", {"format": fmt})["file"]] = f"structure.{fmt}"
    bundle = env.save_images(out / "scene_files.zip")
    if bundle is not None:
        with zipfile.ZipFile(bundle) as zf:
            for member in zf.namelist():
                if Path(member).name in names:
                    with zf.open(member) as src, (out / names[Path(member).name]).open("wb") as dst:
                        shutil.copyfileobj(src, dst)
                    files[names[Path(member).name]] = names[Path(member).name]
        Path(bundle).unlink()
    goal = env.goal
    return {
        "brief": json.loads(brief.model_dump_json()), "goal": goal.as_dict() if goal else {}, "seed": args.seed,
        "planner": "model" if args.model else args.planner, "model": args.model, "actions": actions,
        "instances": args.instances if args.model is None and args.planner == "cem" else 1,
        "simulated_actions": simulated, "check": check.as_dict(), "segments_printed": len(state["segments"]),
        "segments": [{k: g[k] for k in ("layer_frame", "size", "volume", "displacement")} for g in state["segments"]],
        "blocks": state["blocks"], "height": state.get("height_after"), "files": files,
        "structural": check.details.get("structural", "not asked"),
    }


def _dry_run(out: Path, seed: int, plan: dict[str, Any]) -> dict[str, Any]:
    """``deepbuilder execute OUT --dry-run`` on the sim backend: its state, exit code and what it built."""
    import contextlib
    import io

    from fabrication.executor import ExecuteOptions, Executor

    opts = ExecuteOptions(run_dir=str(out), dry_run=True, out=str(out / "execute"), seed=seed, confirm=False)
    shown = io.StringIO()
    with contextlib.redirect_stdout(shown):
        code = Executor(opts, stdout=shown).run()
    record = json.loads((out / "execute" / "record.json").read_text())
    steps = record["episodes"][0]["actions"] if record.get("episodes") else []
    statuses = [s.get("status") for s in steps]
    last: dict[str, Any] = next((s for s in reversed(steps) if "sensed" in s or "info" in s), {})
    return {"state": record.get("state"), "exit_code": code, "statuses": statuses, "record": "execute/record.json",
            "segments": (last.get("sensed") or {}).get("segment_count"), "planned_segments": plan["segments_printed"]}


def add_parser(sub: Any) -> None:
    d = sub.add_parser("design", help="build a designer's brief (JSON) in simulation and write its robot program",
                       formatter_class=Formatter, description=(__doc__ or "").split("\n\n")[1])
    d.add_argument("brief", help="a brief: a JSON file, a JSON object, or a library brief's name "
                   "(agent/briefs/library)")
    d.add_argument("--out", required=True, help="the design's folder (plan.json, tool paths, pictures, program)")
    d.add_argument("--planner", choices=("cem", "scripted"), default="cem",
                   help="cem: the planner on the true model (snapshot / restore); scripted: the brief family's script")
    d.add_argument("--model", default=None, help="a trained goal-env run (deepbuilder train --her ...) instead of a "
                   "planner")
    d.add_argument("--resample-on-fail", action="store_true", help="--model: after a print that printed nothing, "
                   "a sampled action instead of the policy's mean (which would repeat the failed print)")
    d.add_argument("--step-on-fail", action="store_true", help="--model: after a print that printed nothing, the "
                   "policy's mean moved a cell of the field, then farther (a refused tool path is a matter of where "
                   "the print stands; on the held-out briefs it meets more than --resample-on-fail)")
    d.add_argument("--critic-select", action="store_true", help="--model: each action chosen by the run's critic "
                   "among the policy's mean and candidates near it (agent.critic_select: 64 at a spread of 0.1, "
                   "refitted twice); with --step-on-fail on the held-out canopy it met more than either alone")
    d.add_argument("--seed", type=int, default=0, help="the scene's start (its initial blocks) and the planner's draws")
    d.add_argument("--population", type=int, default=8, help="cem: trial actions per round")
    d.add_argument("--iterations", type=int, default=2, help="cem: rounds per committed action")
    d.add_argument("--instances", type=int, default=1, help="cem: scenes that share each round's trials (the same "
                   "plan): with --manager-url as many instances on the manager, working in parallel; in this process "
                   "as many scenes taking turns (pybullet holds the GIL)")
    d.add_argument("--config", default="{}", help="the printing scene's config as JSON, over the brief's and the goal "
                   "env's (e.g. '{\"material\": \"rigid\"}')")
    d.add_argument("--manager-url", default=None, help="plan on this instance manager instead of in this process")
    d.add_argument("--no-execute", action="store_true", help="do not run the program's dry run")
    d.add_argument("--force", action="store_true", help="write over a design already in --out")
    d.set_defaults(fn=cmd_design)
