"""How often a random action prints in the ``printing`` scene: the share that decides whether anything is learned.

For each action parameterisation (the paper's ``joints`` around a centre pose; ``pose``: TCP position + bounded
tilt + yaw + rotation by IK; ``structure``: the pose with its height read as the candidate's depth into what lies
under it) and with / without permission to seed (``seed_on_table``), uniform random actions in
[-1, 1]^7 are played in 30-action episodes from seeded resets (1-3 initial blocks), as an agent's random warm-up
does. Printed: the share per outcome (collision classes, unreachable, each printability reason, printed) and the
centre pose candidates of the joints mode (the nozzle straight down 0.25 m over the field centre: every IK
branch that is collision-free, the case A home pose and UR's zero pose), so the default is chosen by measurement.

Deformation is ``rigid`` and the observation ``none`` here: neither changes where a random action lands, and the
run is four times shorter.

    .venv/bin/python bench/printing_action_share.py [--actions 3000] [--only joints|pose|structure] [--default-centre]
        [--clearance on|off|both]

``--clearance both`` puts each row beside the same row without the sweep of the print tool along the tool path
(``tool_clearance``): what the paper's printability alone calls printable but the nozzle could not print.
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulation.sim.cell import CellSpec
from simulation.sim.pose_action import DOWN
from simulation.sim.ur10 import NOZZLE_TCP_OFFSET
from simulation.sim.ur_ik import ik_all
from simulation.worker.scenes.printing import ActArgs, PrintingConfig, PrintingScene, ResetArgs


def centre_candidates(field: tuple[float, float], height: float) -> dict[str, tuple[float, ...]]:
    """Named joint vectors: the collision-free IK branches of a nozzle-down pose, case A home, UR zero."""
    from simulation.sim.cell import Cell

    cell = Cell(CellSpec(block_source=False), tool="nozzle")
    tcp = np.eye(4)
    tcp[:3, :3] = DOWN
    tcp[:3, 3] = [field[0], field[1], height]
    flange = tcp @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -NOZZLE_TCP_OFFSET], [0, 0, 0, 1.0]])
    out: dict[str, tuple[float, ...]] = {}
    for i, q in enumerate(ik_all(flange)):
        if cell.check(q).free:
            out[f"down_branch{i}"] = tuple(float(v) for v in q)
    cell.close()
    out["case_a_home"] = CellSpec().home
    out["ur_zero"] = (0.0,) * 6
    return out


#: the tool sweep's time (ms) of every swept candidate of the last :func:`run` (``tool_clearance`` rows)
SWEEP_MS: list[float] = []


def run(cfg: PrintingConfig, actions: int, seed: int) -> tuple[collections.Counter[str], float]:
    rng = np.random.default_rng(seed)
    SWEEP_MS.clear()
    with tempfile.TemporaryDirectory() as tmp:
        scene = PrintingScene(cfg, Path(tmp))
        outcomes: collections.Counter[str] = collections.Counter()
        t0 = time.perf_counter()
        for k in range(actions):
            if k % 30 == 0:
                scene.reset(ResetArgs(seed=seed * 100_003 + k))
            info = scene.act(ActArgs(action=rng.uniform(-1, 1, 7).tolist()))
            if info.get("tool_sweep") is not None:
                SWEEP_MS.append(1e3 * info["time_s"]["sweep"])
            if not info["ik"]:
                outcomes["ik_failed"] += 1
            elif info["collision"] != "none":
                outcomes[f"collision_{info['collision']}"] += 1
            elif not info["reachable"]:
                outcomes["unreachable"] += 1
            elif info["toolpath_failed"]:
                outcomes["toolpath_failed"] += 1
            elif info["printable"]:
                outcomes["printed"] += 1
            else:
                outcomes[info["printability_reason"]] += 1
        seconds = time.perf_counter() - t0
        scene.close()
    return outcomes, seconds / actions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--actions", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", choices=["joints", "pose", "structure"], default=None)
    ap.add_argument("--default-centre", action="store_true", help="joints: the configured centre pose only")
    ap.add_argument("--clearance", choices=["on", "off", "both"], default="on",
                    help="tool_clearance (the print tool swept along the tool path): on, off (the paper) or both")
    args = ap.parse_args()
    base = PrintingConfig(material="rigid", encoder="none")
    sweeps = {"on": (True,), "off": (False,), "both": (True, False)}[args.clearance]
    rows = []
    if args.only in (None, "joints"):
        centres = ({"default": base.centre_pose} if args.default_centre
                   else centre_candidates(base.field_center, 0.25))
        for name, centre in centres.items():
            for seed_on_table in (True, False):
                for sweep in sweeps:
                    cfg = base.model_copy(update={"centre_pose": centre, "seed_on_table": seed_on_table,
                                                  "tool_clearance": sweep})
                    rows.append((f"joints {name}{'' if sweep else ' no-sweep'}", seed_on_table,
                                 *run(cfg, args.actions, args.seed)))
                    print(_line(rows[-1]), flush=True)
    if args.only in (None, "pose"):
        for seed_on_table in (True, False):
            for sweep in sweeps:
                cfg = base.model_copy(update={"action_mode": "pose", "seed_on_table": seed_on_table,
                                              "tool_clearance": sweep})
                rows.append((f"pose{'' if sweep else ' no-sweep'}", seed_on_table, *run(cfg, args.actions, args.seed)))
                print(_line(rows[-1]), flush=True)
    if args.only in (None, "structure"):
        for seed_on_table in (True, False):
            for sweep in sweeps:
                cfg = base.model_copy(update={"action_mode": "pose", "pose_height": "structure",
                                              "seed_on_table": seed_on_table, "tool_clearance": sweep})
                rows.append((f"structure{'' if sweep else ' no-sweep'}", seed_on_table,
                             *run(cfg, args.actions, args.seed)))
                print(_line(rows[-1]), flush=True)
    print(f"\n{args.actions} random actions per row, 30-action episodes, 1-3 initial blocks, seed {args.seed}")
    print("command: .venv/bin/python bench/printing_action_share.py " + " ".join(sys.argv[1:]))


def _line(row: tuple) -> str:
    name, seed_on_table, outcomes, per_action = row
    n = sum(outcomes.values())
    share = outcomes["printed"] / n
    lo, hi = _wilson(outcomes["printed"], n)
    rest = ", ".join(f"{k} {v / n:.1%}" for k, v in outcomes.most_common() if k != "printed")
    sweep = (f" | sweep of {len(SWEEP_MS)} candidates: p50 {np.median(SWEEP_MS):.1f} ms, mean "
             f"{np.mean(SWEEP_MS):.1f} ms" if SWEEP_MS else "")
    return (f"{name:<22} seed_on_table={seed_on_table!s:<5} printed {share:6.2%} (95% {lo:.2%}-{hi:.2%}) "
            f"{per_action * 1e3:5.1f} ms/action | {rest}{sweep}")


def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return 0.0, 0.0
    p = k / n
    d = 1 + z * z / n
    c = p + z * z / (2 * n)
    r = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (c - r) / d, (c + r) / d


if __name__ == "__main__":
    main()
