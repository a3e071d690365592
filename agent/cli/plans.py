"""``deepbuilder plans``: the named plans (:mod:`agent.plans`), their flags and what they measured."""

from __future__ import annotations

import argparse
from typing import Any

from agent.cli.common import Formatter


def cmd_plans(args: argparse.Namespace) -> int:
    from agent.plans import PLANS

    for (case, name), plan in PLANS.items():
        if args.case is not None and case != args.case:
            continue
        print(f"{name} (case {case}): {plan.summary}")
        print(f"  measured: {plan.measured}")
        print(f"  reproduce: {plan.command('reproduce')}")
        print(f"  train:     {plan.command('train')}")
        print(f"  as a plan: deepbuilder reproduce case-{case} --plan {name}  (flags given besides override it)")
    return 0


def add_parser(sub: Any) -> None:
    """Register ``plans``."""
    p = sub.add_parser("plans", help="the named plans (--plan NAME of train and reproduce): their flags and figures",
                       formatter_class=Formatter)
    p.add_argument("--case", choices=("a", "b"), default=None, help="only this case's plans")
    p.set_defaults(fn=cmd_plans)
