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
import logging
import sys

from agent import cases
from agent.cli import cae, cluster, design, evaluate, execute, plans, reproduce, train
from agent.cli.common import Formatter, UsageError, resolve_env
from services.logging import configure_logging

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    """The ``deepbuilder`` parser: each command group registers its own sub-parser (``agent.cli.<group>``)."""
    parser = argparse.ArgumentParser(prog="deepbuilder", description=(__doc__ or "").split("\n")[0],
                                     formatter_class=Formatter)
    parser.add_argument("--log-level", default="INFO", help="DEBUG, INFO, WARNING or ERROR")
    sub = parser.add_subparsers(dest="cmd", required=True)
    train.add_parser(sub)
    evaluate.add_parser(sub)
    reproduce.add_parser(sub)
    cae.add_parser(sub)
    execute.add_parser(sub)
    design.add_parser(sub)
    plans.add_parser(sub)
    cluster.add_cluster_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command. A mistake the user can fix (every ``SystemExit`` with a message) is printed as one line
    to stderr, ``deepbuilder CMD: ...``, and ends with status 2, without a traceback (:class:`UsageError`)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if getattr(args, "plan", None) is not None:
            args = _with_plan(parser, argv, args)
        return _run(args)
    except SystemExit as exc:
        if isinstance(exc, UsageError):
            message = exc.message
        elif isinstance(exc.code, str):
            message = exc.code
        else:
            raise
        prefix = f"deepbuilder {args.cmd}: "
        message = message if message.startswith("deepbuilder") else prefix + message
        print(message, file=sys.stderr)
        raise UsageError(message) from None


def _with_plan(parser: argparse.ArgumentParser, argv: list[str], args: argparse.Namespace) -> argparse.Namespace:
    """``args`` parsed again with ``--plan``'s flags before the user's (:func:`agent.plans.expand`)."""
    from agent.plans import UnknownPlan, expand

    if args.cmd == "reproduce":
        case = args.case[-1]
    else:
        case = cases.case_of(resolve_env(args.env, args.case_study, args.local, args.default_env)).name
    try:
        expanded = expand(argv, args.cmd, case, args.plan)
    except UnknownPlan as exc:
        raise UsageError(f"deepbuilder {args.cmd}: {exc}") from None
    again = parser.parse_args(expanded)
    again.plan_argv = expanded
    return again


def _run(args: argparse.Namespace) -> int:
    if hasattr(args, "default_env"):  # the subcommands with an environment group (common.env_args)
        args.env_given = args.env is not None or args.local or getattr(args, "case_study", None) is not None
        args.env_explicit = args.env is not None
        args.env = resolve_env(args.env, getattr(args, "case_study", None), args.local, args.default_env)
        args.env_resolved = True
    configure_logging(args.log_level)
    if getattr(args, "plan_argv", None):
        log.info("--plan %s: deepbuilder %s", args.plan, " ".join(args.plan_argv))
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


__all__ = ["build_parser", "main"]
