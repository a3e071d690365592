"""Benchmark: the cost of one 1/240 s physics step with the UR10 in the world, as a massless multibody
(URDF) and as static bodies (simulation.sim.arm_bodies), with a 10-block tower resting next to it.

    .venv/bin/python bench/stacking_arm_step.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pybullet as p

from simulation.sim import world
from simulation.sim.arm_bodies import ArmBodies
from simulation.sim.cell import CellSpec
from simulation.sim.ur10 import UR10Spec, load

HOME = CellSpec().home


def step_us(arm: str, steps: int = 1000) -> float:
    c = world.connect()
    try:
        world.create_table(c, world.TableSpec(size_xy=(2.0, 2.0), center_xy=(-0.6, 0.0)))
        world.create_floor(c, -0.8)
        for k in range(10):
            world.create_block(c, world.BlockSpec(), (-0.7, 0.0, 0.08 * k + 0.04 + 1e-4))
        if arm == "multibody":
            body = load(c, UR10Spec(massless=True))
            for j, v in enumerate(HOME):
                p.resetJointState(body, j, v, physicsClientId=c)
        elif arm == "static bodies":
            ArmBodies(c).set_pose(HOME, 0.07)
        for _ in range(240):
            p.stepSimulation(physicsClientId=c)
        t0 = time.perf_counter()
        for _ in range(steps):
            p.stepSimulation(physicsClientId=c)
        return (time.perf_counter() - t0) / steps * 1e6
    finally:
        world.disconnect(c)


def main() -> None:
    lines = [f"command: {' '.join([Path(sys.executable).name, *sys.argv])}", "",
             "| arm in the world | us per step, median of 5 |", "|---|---|"]
    for arm in ("none", "multibody", "static bodies"):
        lines.append(f"| {arm} | {np.median([step_us(arm) for _ in range(5)]):.1f} |")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
