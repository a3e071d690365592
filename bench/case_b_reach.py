"""How high the printing cell can print over its play field: the highest nozzle (TCP) position over a grid of the
field that the UR10 reaches within the planner's joint limits without a collision (self, table, the safety planes),
the nozzle straight down or leaning up to ``max_tilt_deg``, at several yaws. A print's top lies at the nozzle, so no
structure on the field can be taller than this (plus a segment's embed); issue 30's seeding target (>= 1.5x the best
constant's table column) is read against it.

    .venv/bin/python bench/case_b_reach.py [--grid 11] [--step 0.01]
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np


def rot(axis: str, angle: float) -> np.ndarray:
    """A rotation (3, 3) about the x or z axis by ``angle`` rad."""
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grid", type=int, default=11, help="positions per side of the field")
    ap.add_argument("--step", type=float, default=0.01, help="height step, m")
    args = ap.parse_args()

    from simulation.sim.pose_action import DOWN
    from simulation.sim.printing_cell import PrintCell
    from simulation.sim.ur_ik import ik_nearest
    from simulation.worker.scenes.printing_spec import PrintingConfig

    cfg = PrintingConfig(action_mode="pose", pose_height="structure")
    cell = PrintCell(cfg)
    (fx, fy), (sx, sy) = cfg.field_center, cfg.field_size
    tilts = sorted({0.0, math.radians(cfg.max_tilt_deg) / 2, math.radians(cfg.max_tilt_deg)})
    yaws = np.linspace(-math.pi, math.pi, 8, endpoint=False)

    def free(tcp: np.ndarray) -> bool:
        q = ik_nearest(tcp, cell.cell.tcp_offset, cell.centre, cell.spec.planning_lower, cell.spec.planning_upper)
        return q is not None and cell.check(q).cls == "none"

    by_tilt: dict[str, float] = {}
    best: dict[str, float] = {"z": 0.0}
    for tilt in tilts:
        top = 0.0
        for x in np.linspace(fx - sx / 2, fx + sx / 2, args.grid):
            for y in np.linspace(fy - sy / 2, fy + sy / 2, args.grid):
                for yaw in yaws:
                    rotation = rot("z", float(yaw)) @ DOWN @ rot("x", tilt)
                    z = top + args.step
                    while z < cell.spec.plane_top_z:  # the cell's ceiling
                        tcp = np.eye(4)
                        tcp[:3, :3] = rotation
                        tcp[:3, 3] = [x, y, z]
                        if not free(tcp):
                            break
                        top = z
                        if z > best["z"]:
                            best = {"z": round(z, 3), "x": round(float(x), 3), "y": round(float(y), 3),
                                    "tilt_deg": round(math.degrees(tilt), 1), "yaw_deg": round(math.degrees(yaw), 1)}
                        z += args.step
        by_tilt[f"{math.degrees(tilt):.1f}"] = round(top, 3)
    cell.close()
    print(json.dumps({"highest_tcp_z_m": best, "highest_by_tilt_deg": by_tilt, "field_center": list(cfg.field_center),
                      "field_size": list(cfg.field_size), "grid": args.grid, "step_m": args.step,
                      "command": f".venv/bin/python bench/case_b_reach.py --grid {args.grid} --step {args.step}"}))


if __name__ == "__main__":
    main()
