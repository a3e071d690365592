"""Named plans: the settings a figure of ``bench/RESULTS.md`` was measured with, as ``train`` / ``reproduce`` flags.

``deepbuilder reproduce case-a --plan stack`` is ``deepbuilder reproduce case-a`` with the plan's flags put first, so
that every flag written on the command line after or before ``--plan`` overrides the plan's value (argparse keeps the
last value of an option); a switch the plan turns on (``--straight-down``) stays on. ``deepbuilder plans`` lists
them. The paper's settings are the defaults of both commands: the plans ``paper`` (case a and case b) name them.
"""

from __future__ import annotations

from dataclasses import dataclass

from agent.errors import UnknownPlan


@dataclass(frozen=True)
class Plan:
    """One named plan: its case (``"a"`` or ``"b"``), what it is, what it measured (with the figure's place), the
    algorithm (``None``: the command's default) and the flags both ``train`` and ``reproduce`` take."""

    name: str
    case: str
    summary: str
    measured: str
    flags: tuple[str, ...]
    algo: str | None = None
    backend: str | None = None

    def argv(self, command: str) -> list[str]:
        """The flags for ``command`` (``train`` or ``reproduce``): the algorithm as ``--algo`` / ``--algos``."""
        out: list[str] = []
        if self.algo is not None:
            out += ["--algos" if command == "reproduce" else "--algo", self.algo]
        if self.backend is not None:
            out += ["--backend", self.backend]
        return out + list(self.flags)

    def command(self, command: str = "reproduce") -> str:
        """The plan written out as one shell command (quotes around JSON)."""
        head = ["deepbuilder", command] + ([f"case-{self.case}"] if command == "reproduce" else
                                           ([] if self.case == "a" else ["--case", "b"]))
        return " ".join(head + [f"'{a}'" if a.startswith("{") else a for a in self.argv(command)])


#: case A: one stack from the empty field, 20 drops; the structure action without the lean and the yaw, the drop's
#: aim anchored on the observed tip, five critics (bench/RESULTS.md, "Case A: the straight-down action, the spare
#: drops, and more critics")
STACK = Plan(
    name="stack", case="a",
    summary="SAC (sbx), the structure action straight down (x, y, clearance) anchored on the observed tip, the tip "
    "observed, the tall reward, success at 11 blocks, five layer-normalised critics given the drop relative to the tip",
    measured="5 seeds x 3000 plays: 11.0 [11.0, 11.0] blocks on every seed (best constant = oracle = 11; random 1.9); "
    "with stacks standing (--config '{\"initial_stacks\": [2, 3], \"initial_stack_blocks\": [3, 5]}' --play-length 6) "
    "9.0 [8.1, 9.7] at 3000, at the oracle's 9.9 on every seed from play 500 to 1500 (best constant 5.8; 9.0 in the "
    "anchored frame)",
    algo="sac", backend="sbx",
    flags=("--action", "structure", "--straight-down", "--observe", "heights+tip", "--reward", "tall",
           "--success-stack", "11", "--lr", "1e-4", "--gradient-steps-per-action", "0.25", "--ent-coef", "auto_0.01",
           "--target-entropy", "-3", "--mean-reg", "0.1", "--mean-reg-offset", "--critic-layer-norm",
           "--critic-relative", "tip", "--actor-relative", "tip", "--n-critics", "5"),
)

#: case B without seeding: prints on the sensed blocks (bench/RESULTS.md, the summary rows of issue 30)
SENSE = Plan(
    name="sense", case="b",
    summary="SAC (sbx), the structure-relative pose action, the heights16 state with the blocks' tops and the last "
    "action's outcome, no seeding on the table, the print-gated reward, the critic given the print relative to each "
    "block's top",
    measured="5 seeds x 300 plays: 11.2 [10.6, 12.4] segments a play on the blocks, the single-block sweep 20-25 of 25 "
    "(best constant 7.2 and 4 of 25, oracle 20.5 and 25)",
    algo="sac", backend="sbx",
    flags=("--action", "structure", "--observe", "encoded+objects+last", "--config",
           '{"encoder": "heights16", "seed_on_table": false}', "--reward", '{"proximity_when": "printable"}',
           "--ent-coef", "auto_0.01", "--lr", "1e-4", "--gradient-steps-per-action", "0.25",
           "--critic-relative", "objects"),
)

PAPER_A = Plan(name="paper", case="a", summary="the paper's case A settings (the commands' defaults): the joint "
               "action, the height field, the paper's reward and hyper-parameters",
               measured="5 seeds x 3000 plays: SAC 1.40 [1.15, 1.50] blocks, TD3 2.60 [2.45, 2.70] (random 0.71)",
               flags=())
PAPER_B = Plan(name="paper", case="b", summary="the paper's case B settings (the commands' defaults): the joint "
               "action, the CAE-144 state, the paper's reward and hyper-parameters, seeding on the table allowed",
               measured="the joint action prints 0.9 % of random actions (bench/RESULTS.md, issue 10); the learning "
               "figures were measured with the pose actions",
               flags=())

PLANS: dict[tuple[str, str], Plan] = {(p.case, p.name): p for p in (PAPER_A, STACK, PAPER_B, SENSE)}


def plan_for(case: str, name: str) -> Plan:
    """The plan ``name`` of case ``case`` (``"a"`` / ``"b"``); :class:`UnknownPlan` naming the case's plans."""
    try:
        return PLANS[(case, name)]
    except KeyError:
        names = sorted(n for c, n in PLANS if c == case)
        others = sorted(c for c, n in PLANS if c != case and n == name)
        hint = f"; {name} is a plan of case {others[0]}: add --case {others[0]}" if others else ""
        raise UnknownPlan(f"expected --plan {' or '.join(names)} for case {case}, got {name!r}{hint}") from None


def expand(argv: list[str], command: str, case: str, name: str) -> list[str]:
    """``argv`` (the ``deepbuilder`` arguments) with plan ``name``'s flags inserted right after ``command``, before
    every flag the user wrote (which therefore override the plan's)."""
    plan = plan_for(case, name)
    at = argv.index(command) + 1
    return argv[:at] + plan.argv(command) + argv[at:]


__all__ = ["PLANS", "Plan", "UnknownPlan", "expand", "plan_for"]
