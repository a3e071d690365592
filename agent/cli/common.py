"""What every ``deepbuilder`` command group shares: the help formatter, the environment options and how they
become an env id and its kwargs, and the check that the instance manager answers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
from collections.abc import Mapping
from typing import Any

from agent import cases
from agent.envs import printing_api, scene_api

logger = logging.getLogger(__name__)


class UsageError(SystemExit):
    """A mistake the user can fix: ``main`` prints its one line (what was expected, what came, what to do) to
    stderr, without a traceback, and the process exits with status 2 (as argparse's own usage errors)."""

    def __init__(self, message: str) -> None:
        super().__init__(2)
        self.message = message

    def __str__(self) -> str:
        return self.message


def default_manager_url(environ: Mapping[str, str] | None = None) -> str:
    """The instance manager a command reaches without ``--manager-url``: ``$DEEPBUILDER_MANAGER_URL``, else the
    host and port ``make up`` starts it on (``$DEEPBUILDER_HOST``, loopback for a wildcard address, and
    ``$DEEPBUILDER_MANAGER_PORT``, 8000)."""
    env = os.environ if environ is None else environ
    if env.get("DEEPBUILDER_MANAGER_URL"):
        return env["DEEPBUILDER_MANAGER_URL"].rstrip("/")
    host = env.get("DEEPBUILDER_HOST") or "127.0.0.1"
    if host in ("0.0.0.0", "::", ""):
        host = "127.0.0.1"
    if ":" in host and not host.startswith("["):
        host = f"[{host}]"
    return f"http://{host}:{env.get('DEEPBUILDER_MANAGER_PORT') or 8000}"


def json_object(text: str, option: str) -> dict[str, Any]:
    """``text`` of ``option`` as a JSON object, or a one-line :class:`UsageError` saying where it broke."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"expected {option} to be a JSON object, got {text!r} (invalid JSON: {exc}); quote it "
                         f"for the shell, e.g. {option} '{{\"key\": 1}}'") from None
    if not isinstance(value, dict):
        raise UsageError(f"expected {option} to be a JSON object, got {text!r} (a {type(value).__name__})")
    return value


#: the scene of each case's env ids (its config model is in the scene's light spec module)
SCENE_SPECS = {"a": "simulation.worker.scenes.block_stacking_spec:SPEC",
               "b": "simulation.worker.scenes.printing_spec:SPEC"}


def check_scene_config(env_id: str, config: Mapping[str, Any], option: str = "--config") -> None:
    """A :class:`UsageError` naming the key when ``config`` is not the scene's config: an unknown key (with the
    valid ones) or a value of the wrong kind."""
    import pydantic

    from simulation.worker.scenes.spec import load_spec

    model = load_spec(SCENE_SPECS[cases.case_of(env_id).name]).config
    unknown = sorted(set(config) - set(model.model_fields))
    if unknown:
        raise UsageError(f"expected {option} keys of case {cases.case_of(env_id).name}'s scene, got unknown "
                         f"{', '.join(map(repr, unknown))}; valid keys: {', '.join(sorted(model.model_fields))}")
    try:
        model.model_validate(dict(config))
    except pydantic.ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise UsageError(f"expected {option} key {where!r} to be valid, got {first.get('input')!r}: "
                         f"{first['msg']}") from None


def check_reward(env_id: str, reward: str | Mapping[str, Any]) -> None:
    """A :class:`UsageError` for a reward preset or field the case does not have (naming the valid ones)."""
    from agent.rewards import PRESETS, RewardParams, params_from

    case = cases.case_of(env_id)
    presets: Mapping[str, Any] = PRESETS
    cls: type[Any] = RewardParams
    if case is not cases.CASE_A:
        from agent.rewards_printing import PRESETS as PRINT_PRESETS
        from agent.rewards_printing import PrintRewardParams

        presets, cls = PRINT_PRESETS, PrintRewardParams
    if isinstance(reward, str) and reward not in presets:
        raise UsageError(f"expected --reward to be a preset of case {case.name} ({', '.join(sorted(presets))}) or a "
                         f"JSON object of its fields, got {reward!r}")
    fields = sorted({f.name for f in dataclasses.fields(cls)} | {"preset"})
    unknown = sorted(set(reward) - set(fields)) if isinstance(reward, Mapping) else []
    if unknown:
        raise UsageError(f"expected --reward fields of case {case.name}, got unknown {', '.join(map(repr, unknown))}; "
                         f"valid fields: {', '.join(fields)}")
    try:
        params_from(reward, presets, cls)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"expected a valid --reward for case {case.name}, got {reward!r}: {exc}") from None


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


#: ``--observe``: each case's observations (from the light scene_api / printing_api, so that the CLI's help does not
#: import the envs)
OBSERVE_OF = {"a": scene_api.OBSERVATIONS, "b": printing_api.OBSERVATIONS}
OBSERVE_CHOICES = (*scene_api.OBSERVATIONS, *printing_api.OBSERVATIONS)

#: ``--action``: the scene config keys of each action parameterisation
ACTIONS: dict[str, dict[str, str]] = {
    "joints": {"action_mode": "joints"},
    "pose": {"action_mode": "pose"},
    "structure": {"action_mode": "pose", "pose_height": "structure"},
}


def add_target_entropy(p: argparse.ArgumentParser) -> None:
    """``--target-entropy`` (train and reproduce): SAC's target entropy per action dimension."""
    p.add_argument("--target-entropy", type=float, default=None, metavar="NATS_PER_DIM",
                   help="SAC/TQC/CrossQ target entropy per action dimension for a learned coefficient (default: "
                   "SB3's -1; lower, e.g. -3, keeps the policy narrower, as placing on a block or a stack needs)")


def add_plan(p: argparse.ArgumentParser) -> None:
    """``--plan`` (train and reproduce): a named plan's flags first (:mod:`agent.plans`; ``deepbuilder plans``)."""
    from agent.plans import PLANS

    names = ", ".join(f"{name} (case {case})" for case, name in PLANS)
    p.add_argument("--plan", default=None, metavar="NAME",
                   help=f"start from a named plan's settings, what a figure of bench/RESULTS.md was measured with: "
                   f"{names}; every flag given besides overrides the plan's value (deepbuilder plans lists their "
                   f"flags) (default: none, the paper's settings)")


def add_replay_ratio(p: argparse.ArgumentParser) -> None:
    """``--gradient-steps-per-action`` (train and reproduce): SAC's (TQC's, CrossQ's) replay ratio."""
    p.add_argument("--gradient-steps-per-action", type=float, default=None, metavar="RATIO",
                   help="SAC/TQC/CrossQ gradient steps per action, the replay ratio (default: the case's, 1; lower, "
                   "e.g. 0.25, updates the critic less often on the same data)")


def check_replay_ratio(ratio: float | None) -> None:
    """``--gradient-steps-per-action`` in (0, 20]: ``SystemExit`` (a one-line error) otherwise."""
    if ratio is not None and not 0 < ratio <= 20:
        raise SystemExit(f"expected --gradient-steps-per-action in (0, 20], got {ratio}")


def add_mean_reg(p: argparse.ArgumentParser) -> None:
    """``--mean-reg`` (train and reproduce): SAC's (sbx) pre-tanh mean penalised in the actor loss."""
    p.add_argument("--mean-reg", type=float, default=None, metavar="COEF",
                   help="SAC with --backend sbx: add COEF * mean(mu^2) of the policy's pre-tanh mean to the actor "
                   "loss, so that a mean driven past the action box's bound (where tanh's gradient vanishes and the "
                   "policy stays) is pulled back; Haarnoja et al.'s original code used 1e-3 (default: 0, none)")
    p.add_argument("--critic-layer-norm", action="store_true",
                   help="SAC with --backend sbx: layer normalisation after each hidden layer of the critic, which "
                   "keeps a critic's values from drifting over a long run (default: none)")
    p.add_argument("--n-critics", type=int, default=None, metavar="N",
                   help="SAC, TD3 or TQC: N critics instead of 2, their least value the target and the actor's "
                   "objective (sbx's and SB3's n_critics), so that where the critics disagree -- actions far from "
                   "any the run has tried -- the value is low rather than an extrapolation the actor chases "
                   "(default: 2)")
    p.add_argument("--n-step", type=int, default=None, metavar="N",
                   help="the critic's targets over N steps of the play (the rewards of N drops, then the critic; "
                   "SB3's NStepReplayBuffer), so that what a drop costs a few drops later reaches its value sooner; "
                   "SAC, TD3, TQC; not with a goal env (default: 1, the one-step target)")
    p.add_argument("--mean-reg-offset", action="store_true",
                   help="with --mean-reg and --actor-relative: penalise the actor's offset from its anchor (the aim "
                   "pulled toward the tip) rather than its anchored mean (the aim pulled toward the field's centre)")


def sac_options(args: argparse.Namespace, actor_pairs: list[list[int]], backend: str, algo: str,
                goal_env: bool = False) -> None:
    """``--mean-reg-offset`` checked against ``--mean-reg`` and the actor's pairs, ``--critic-layer-norm``,
    ``--n-step`` and ``--n-critics`` against the learner: ``UsageError``."""
    from agent import learners

    try:
        if args.mean_reg_offset:
            learners.check_mean_reg_offset(args.mean_reg or 0.0, actor_pairs)
        if args.critic_layer_norm:
            learners.check_critic_layer_norm(backend, algo)
        if args.n_step is not None:
            learners.check_n_step(args.n_step, goal_env)
        if args.n_critics is not None:
            learners.check_n_critics(args.n_critics, algo)
    except ValueError as exc:
        raise UsageError(f"deepbuilder {args.cmd}: {exc}") from None


def add_critic_relative(p: argparse.ArgumentParser) -> None:
    """``--critic-relative`` (train and reproduce): SAC's (sbx) critic given the action relative to the state."""
    p.add_argument("--critic-relative", default=None, metavar="tip|objects|OBS:ACT,...",
                   help="SAC with --backend sbx: give the critic action[ACT] - obs[OBS] and its norm besides the "
                   "observation and the action, so that it resolves an aim of a few cm; 'tip' (case A with --observe "
                   "heights+tip): the drop's x, y against the tallest stack's; 'objects' (case b with --observe "
                   "encoded+objects and the pose action): the print's x, y against each block's structure and the "
                   "tallest (default: none, the plain critic)")


def add_actor_relative(p: argparse.ArgumentParser) -> None:
    """``--actor-relative`` (train and reproduce): SAC's (sbx) actor aiming relative to what the state locates."""
    p.add_argument("--actor-relative", default=None, metavar="tip|OBS:ACT,...",
                   help="SAC with --backend sbx: offset the actor's pre-tanh mean of action ACT by atanh(obs[OBS]), "
                   "so that it aims relative to what the observation locates and a zero output drops there; 'tip' "
                   "(case A with --observe heights+tip): the drop's x, y from the tallest stack's top (reproduce "
                   "--best-constant then also searches the best constant in that frame) (default: none)")


def actor_relative(args: argparse.Namespace, backend: str, algo: str, env_id: str,
                   kwargs: dict[str, Any]) -> list[list[int]]:
    """The ``[[obs, act], ...]`` pairs of ``--actor-relative`` (``[]`` without it), checked: ``UsageError``."""
    return _relative_pairs(args, "actor", backend, algo, env_id, kwargs)


def critic_relative(args: argparse.Namespace, backend: str, algo: str, env_id: str,
                    kwargs: dict[str, Any]) -> list[list[int]]:
    """The ``[[obs, act], ...]`` pairs of ``--critic-relative`` (``[]`` without it), checked: ``UsageError``."""
    return _relative_pairs(args, "critic", backend, algo, env_id, kwargs)


def _relative_pairs(args: argparse.Namespace, what: str, backend: str, algo: str, env_id: str,
                    kwargs: dict[str, Any]) -> list[list[int]]:
    from agent import learners
    from agent.relative import critic_pairs

    spec = getattr(args, f"{what}_relative", None)
    if not spec:
        return []
    try:
        pairs = critic_pairs(spec, env_id, kwargs, flag=f"--{what}-relative")
        (learners.check_critic_pairs if what == "critic" else learners.check_actor_pairs)(backend, algo, pairs)
    except ValueError as exc:
        raise UsageError(f"deepbuilder {args.cmd}: {exc}") from None
    return pairs


def env_args(p: argparse.ArgumentParser, default_env: str = MANAGER_ENV, case_option: bool = True) -> None:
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
    g.add_argument("--manager-url", default=None, help="the instance manager (make up starts it) (default: "
                   "$DEEPBUILDER_MANAGER_URL, else http://$DEEPBUILDER_HOST:$DEEPBUILDER_MANAGER_PORT as make up "
                   "uses them: http://127.0.0.1:8000)")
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
                   help="what the agent sees -- case a: heights (the paper's 12 x 12 height field) or heights+tip "
                   "(and the tallest stack's top: x, y over the field, height, blocks); case b: encoded (the scene "
                   "config's encoder of the state) or encoded+objects (and per initial block where it stands and the "
                   "top of the structure on it, and the tallest structure's top) or encoded+objects+last (and what "
                   "the last action did: printed, collided, its values) (default: heights / encoded)")
    g.add_argument("--aim", choices=printing_api.AIMS, default=None,
                   help="case b with --action structure: what the action's x, y mean -- field (a point of the play "
                   "field, the scene's) or block (8 values: the first chooses an initial block, the next two an offset "
                   "from the top of the structure on it: an object-centric action) (default: field)")
    g.add_argument("--screenshots", action="store_true", help="save a screenshot after every action (off: the "
                   "images zip stays empty)")
    g.add_argument("--success-stack", type=int, default=None, metavar="BLOCKS",
                   help="case a: end a play as a success once the tallest stack has this many blocks (the robot's "
                   "reach is 11 with the structure action: every drop after it collides and is penalised) "
                   "(default: never, the paper's)")
    g.add_argument("--straight-down", action="store_true", default=None,
                   help="case a with a pose action (--action pose or structure): the action is x, y and the height "
                   "(or clearance) alone; the block drops straight down and unturned (the lean and the yaw held at 0, "
                   "as the oracle and the best constant hold them)")
    g.add_argument("--play-length", type=int, default=None, metavar="ACTIONS",
                   help="actions per play: case a's drops (the paper's 20), case b's prints (the paper's 30); fewer "
                   "with stacks already standing (--config '{\"initial_stacks\": [2, 3]}') make building on what "
                   "stands the only way to a tall stack (default: the paper's)")
    g.add_argument("--obs-noise", type=float, default=None, help="std of the observation noise (default: the env's, "
                   "0.01)")
    g.add_argument("--reward", default=None, help="the reward: a preset (case a: paper; stack -- growth rising "
                   "with the stack's level; net -- the paper's, and levels a stack loses give back their growth, so "
                   "that knocking a stack down and building it again pays nothing; tall -- net with the growth "
                   "rising with the level, what makes a learner stack; case b: paper, original, fe) or a JSON "
                   "object of fields over a preset (case a: agent.rewards.RewardParams, e.g. '{\"growth_per_level\": "
                   "0.5}'; case b: agent.rewards_printing.PrintRewardParams, e.g. '{\"proximity_when\": "
                   "\"printable\"}': proximity paid only with a printable candidate; '{\"field_only\": true}': a print "
                   "paid for its share inside the play field) (default: paper)")
    g.add_argument("--scene-target", default=None, help="in-process ids: another scene class, 'module:Class'")
    p.set_defaults(default_env=default_env)


def resolve_env(env: str | None, case: str | None, local: bool, default_env: str = MANAGER_ENV) -> str:
    """The env id of ``--env`` / ``--case`` / ``--local``: ``--env`` as given (``--local`` turns it into its in-process
    twin, e.g. ``deepbuilder/BlockStackingGoal-v0`` into ``deepbuilder/BlockStackingGoalLocal-v0``, or else its case's
    in-process id); else the ``--case``'s (default: ``default_env``'s case) manager id, or its local id with
    ``--local``. ``--case`` that contradicts ``--env`` exits with both."""
    if env is not None and case is not None and cases.case_of(env).name != case:
        raise SystemExit(f"expected --env of case {case} with --case {case}, got --env {env} (case "
                         f"{cases.case_of(env).name})")
    if env is not None:
        if not local:
            return env
        from agent.envs import ENV_IDS

        twin = env if "Local-v" in env else env.replace("-v", "Local-v", 1)  # a goal id keeps its goal: its twin
        return twin if twin in ENV_IDS else cases.case_of(env).local_env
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


def env_id_of(args: argparse.Namespace) -> str:
    """``args.env`` as ``main`` resolved it (or resolved now, for a namespace straight from the parser)."""
    if getattr(args, "env_resolved", False):
        return str(args.env)
    case = getattr(args, "case_study", None)
    return resolve_env(args.env, case, args.local, getattr(args, "default_env", MANAGER_ENV))


def env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    from agent.envs import ENVS

    env_id = env_id_of(args)
    spec = {e.id: e for e in ENVS}.get(env_id)
    config = json_object(args.config, "--config")
    if not args.scene_target:
        check_scene_config(env_id, config)
    if args.screenshots:
        config[cases.case_of(env_id).screenshot_config_key] = True
    if getattr(args, "action", None):
        config.update(ACTIONS[args.action])
    kwargs: dict[str, Any] = {"config": config}
    if getattr(args, "observe", None):
        name = cases.case_of(env_id).name
        if args.observe not in OBSERVE_OF[name]:
            raise UsageError(f"expected --observe {' or '.join(OBSERVE_OF[name])} for case {name}, got --observe "
                             f"{args.observe}")
        kwargs["observe"] = args.observe
    if getattr(args, "aim", None):
        if cases.case_of(env_id) is not cases.CASE_B:
            raise UsageError(f"expected --aim with case b (the printing scene's initial blocks), got case "
                             f"{cases.case_of(env_id).name}")
        relative = config.get("action_mode") == "pose" and config.get("pose_height") == "structure"
        if args.aim == "block" and not relative:
            raise UsageError("expected --aim block with the structure-relative pose action, got another action: add "
                             "--action structure")
        kwargs["aim"] = args.aim
    if spec is None or spec.needs_manager:
        kwargs["manager_url"] = args.manager_url or default_manager_url()
        token = args.token or os.environ.get("DEEPBUILDER_TOKEN")
        if token:
            kwargs["token"] = token
    if getattr(args, "success_stack", None) is not None:
        if cases.case_of(env_id) is not cases.CASE_A:
            raise UsageError(f"expected --success-stack with case a (a stack of blocks), got case "
                             f"{cases.case_of(env_id).name}")
        kwargs["success_stack"] = args.success_stack
    if getattr(args, "straight_down", None):
        if cases.case_of(env_id) is not cases.CASE_A:
            raise UsageError(f"expected --straight-down with case a (a block dropped), got case "
                             f"{cases.case_of(env_id).name}")
        if config.get("action_mode") != "pose":
            raise UsageError("expected --straight-down with a pose action, got the joint action: add --action "
                             "structure (or pose)")
        kwargs["straight_down"] = True
    if getattr(args, "play_length", None) is not None:
        if not 1 <= args.play_length <= 1000:
            raise UsageError(f"expected --play-length between 1 and 1000 actions, got {args.play_length}")
        kwargs[cases.case_of(env_id).actions_kwarg] = args.play_length
    if args.obs_noise is not None:
        kwargs["obs_noise_std"] = args.obs_noise
    if args.scene_target:
        kwargs["scene_target"] = args.scene_target
    if args.reward is not None:
        reward = args.reward.strip()
        kwargs["reward"] = json_object(reward, "--reward") if reward.startswith("{") else reward
        check_reward(env_id, kwargs["reward"])
    return kwargs
