"""The simulated extruder PLC: thermal behaviour, PID, fan, interlock (a stepped clock, no real waiting)."""

from __future__ import annotations

from fieldbus_gateway.drivers.sim import INTERLOCK_BAND_C, ExtruderPLC


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def make() -> tuple[ExtruderPLC, Clock]:
    clock = Clock()
    return ExtruderPLC(clock=clock), clock


def run(plc: ExtruderPLC, clock: Clock, seconds: float) -> None:
    clock.t += seconds
    plc.advance()


def test_heater_reaches_setpoint_and_holds() -> None:
    plc, clock = make()
    plc.write("GVL.ENABLE", True)
    plc.write("GVL.fMiniNozzleSP", 210.0)
    run(plc, clock, 10)
    assert 25 < plc.temp_c < 200  # first order: it takes time
    run(plc, clock, 200)
    assert abs(plc.read("GVL.FieldTC1") - 2100) <= 10  # x 10, within 1 C
    assert 0 < plc.read("GVL.fHeaterPower") < 100


def test_no_heating_without_enable_and_cooling_back() -> None:
    plc, clock = make()
    plc.write("GVL.fMiniNozzleSP", 210.0)
    run(plc, clock, 100)
    assert plc.read("GVL.FieldTC1") == 250
    plc.write("GVL.ENABLE", True)
    run(plc, clock, 200)
    plc.write("GVL.ENABLE", False)
    run(plc, clock, 60)
    assert plc.temp_c < 150


def test_fan_cools() -> None:
    a, ca = make()
    b, cb = make()
    for plc, clock in ((a, ca), (b, cb)):
        plc.write("GVL.ENABLE", True)
        plc.write("GVL.fMiniNozzleSP", 200.0)
        run(plc, clock, 300)
        plc.write("GVL.ENABLE", False)
    b.write("GVL.bFanOn", True)
    run(a, ca, 30)
    run(b, cb, 30)
    assert b.temp_c < a.temp_c - 10


def test_interlock_until_within_band() -> None:
    plc, clock = make()
    plc.write("GVL.ENABLE", True)
    plc.write("GVL.Override", True)
    plc.write("GVL.fMiniNozzleSP", 220.0)
    assert "within 5 C" in (plc.interlock_reason() or "")
    plc.write("GVL.RunPositive", True)
    run(plc, clock, 1)
    assert plc.read("GVL.bMotorRunning") is False  # refused while cold
    while abs(plc.temp_c - 220.0) > INTERLOCK_BAND_C:
        run(plc, clock, 0.5)
    assert plc.interlock_reason() is None
    plc.write("GVL.RunPositive", True)
    run(plc, clock, 2)
    assert plc.read("GVL.bMotorRunning") is True
    assert plc.read("GVL.fExtrudedMm") > 0
    plc.write("GVL.fMiniNozzleSP", 260.0)  # the nozzle leaves the band: the motor stops
    run(plc, clock, 0.5)
    assert plc.read("GVL.bMotorRunning") is False
    assert plc.read("GVL.bInterlock") is True
    plc.write("GVL.Reset", True)
    run(plc, clock, 0.1)
    assert plc.read("GVL.bInterlock") is False and plc.read("GVL.Reset") is False


def test_stop_is_a_pulse() -> None:
    plc, clock = make()
    plc.write("GVL.ENABLE", True)
    plc.write("GVL.Override", True)
    plc.write("GVL.fMiniNozzleSP", 25.0)
    plc.write("GVL.RunNegative", True)
    run(plc, clock, 1)
    assert plc.read("GVL.nMotorDir") == -1
    plc.write("GVL.Stop", True)
    run(plc, clock, 0.1)
    assert plc.read("GVL.nMotorDir") == 0 and plc.read("GVL.Stop") is False
    assert plc.read("GVL.RunNegative") is False
