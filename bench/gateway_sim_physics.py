"""The sim extruder PLC's physics: heat-up under the PID to several set points, with and without the fan.

Prints, per case, the overshoot above the set point, the time until the nozzle is within the interlock band
(5 C) and the remaining error after 600 s, stepping a simulated clock (no waiting) at two step sizes to show
that the result does not depend on how often the PLC is read (the time scale).

    .venv/bin/python bench/gateway_sim_physics.py
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fieldbus_gateway.drivers.sim import INTERLOCK_BAND_C, KD, KI, KP, ExtruderPLC

CASES = [(60.0, False), (100.0, False), (210.0, False), (260.0, False), (200.0, True), (260.0, True)]


def heat_up(setpoint: float, fan: bool, step_s: float, seconds: float = 600.0) -> tuple[float, float | None, float]:
    """Overshoot (C), time to the band (s, None if never) and final error (C)."""
    now = [0.0]
    plc = ExtruderPLC(clock=lambda: now[0])
    plc.write("GVL.bFanOn", fan)
    plc.write("GVL.ENABLE", True)
    plc.write("GVL.fMiniNozzleSP", setpoint)
    peak, in_band = plc.temp_c, None
    while now[0] < seconds:
        now[0] += step_s
        plc.advance()
        peak = max(peak, plc.temp_c)
        if in_band is None and abs(plc.temp_c - setpoint) <= INTERLOCK_BAND_C:
            in_band = now[0]
    return peak - setpoint, in_band, plc.temp_c - setpoint


def fmt(t: float | None) -> str:
    return "never" if t is None else f"{t:.1f}"


def main() -> None:
    print(f"PID gains KP={KP} /K, KI={KI} /(K s), KD={KD} s/K; interlock band {INTERLOCK_BAND_C} C")
    print("| set point | fan | overshoot (C) | time to band (s) | error after 600 s (C) | same, read every 2 s |")
    print("|---|---|---|---|---|---|")
    for sp, fan in CASES:
        over, band, err = heat_up(sp, fan, 0.1)
        over2, band2, err2 = heat_up(sp, fan, 2.0)
        print(f"| {sp:.0f} | {'on' if fan else 'off'} | {max(over, 0):.2f} | {fmt(band)} | {err:+.2f} | "
              f"{max(over2, 0):.2f} / {fmt(band2)} / {err2:+.2f} |")
    print("command: .venv/bin/python bench/gateway_sim_physics.py")


if __name__ == "__main__":
    main()
