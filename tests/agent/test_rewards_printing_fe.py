"""The ``fe`` reward preset (agent.rewards_printing, issue 31): the structure term's deformation factor from the
scene's finite-element analysis, zero at the structure's limit; bounded and finite for any reply."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agent.envs.printing_api import PrintStepInfo, parse_step
from agent.rewards_printing import FE, PAPER, PRESETS, PrintRewardParams, fe_factor, fe_limit, print_reward
from tests.agent.test_rewards_printing import _random_info, info, printed


def fe_printed(u: float, util: float, **kw: object) -> PrintStepInfo:
    return printed(fe_max_displacement=u, fe_utilisation=util, tcp_state_distance=0.0, tcp_tilt=0.0, **kw)


@pytest.mark.parametrize(("u", "util", "expected"), [
    (0.0, 0.0, 1.0), (0.001, 0.0, 0.5), (0.002, 0.0, 0.0), (0.01, 0.0, 0.0), (0.0, 0.25, 0.75), (0.0, 1.0, 0.0),
    (0.0, 3.0, 0.0), (0.001, 0.7, 0.3), (-0.001, -1.0, 1.0), (math.nan, 0.0, 0.0), (0.0, math.inf, 0.0),
])
def test_fe_factor_is_zero_at_the_limit(u: float, util: float, expected: float) -> None:
    assert fe_factor(fe_printed(u, util)) == pytest.approx(expected)


def test_the_structure_term_uses_fe_not_pbd() -> None:
    assert PRESETS["fe"] is FE and FE.deformation == "fe" and FE.proximity_when == "printable"
    sagging_pbd = fe_printed(0.0, 0.0, displacement_mean=0.05)  # the PBD sag is attachment compliance: ignored
    assert print_reward(sagging_pbd, FE).structure == pytest.approx(FE.w_struct)
    assert print_reward(sagging_pbd, PAPER).structure == 0.0
    at_limit = fe_printed(FE.fe_displacement_limit, 0.1)
    t = print_reward(at_limit, FE)
    assert t.structure == 0.0 and t.f_deformation == 0.0 and t.f_structure == pytest.approx(1.0)
    assert t.total == pytest.approx(t.proximity + t.printability)  # the print still earns the rest
    half = print_reward(fe_printed(0.0, 0.5), FE)
    assert half.structure == pytest.approx(0.5 * FE.w_struct)


def test_hovering_earns_nothing_and_a_collision_nothing() -> None:
    hover = info(tcp_state_distance=0.0, tcp_tilt=0.0, fe_max_displacement=0.0, fe_utilisation=0.0)
    assert print_reward(hover, FE).total == 0.0
    assert print_reward(fe_printed(0.0, 0.0, collision="state"), FE).total == 0.0


def test_without_the_scenes_fe_measures_it_says_what_is_missing() -> None:
    step = parse_step({"collision": "none", "reachable": True, "printable": True, "printability_ratio": 1.0,
                       "height_gain": 0.05, "covered_area_gain": 0.005, "segment_size": [0.1, 0.1, 0.05]})
    assert math.isnan(step.fe_max_displacement)
    with pytest.raises(ValueError, match="fe_analysis"):
        print_reward(step, FE)
    assert print_reward(step, PAPER).total > 0  # the other presets never read them
    parsed = parse_step({"collision": "none", "reachable": True, "fe_max_displacement": 0.001,
                         "fe_utilisation": 0.2})
    assert (parsed.fe_max_displacement, parsed.fe_utilisation) == (0.001, 0.2)


def test_bounded_and_finite_over_adversarial_replies() -> None:
    rng = np.random.default_rng(31)
    corners = (math.nan, math.inf, -math.inf, -1.0, 0.0, 1e-12, 0.002, 1.0, 1e9)
    for _ in range(3000):
        base = _random_info(rng)
        u = float(rng.choice(corners)) if rng.random() < 0.3 else float(rng.uniform(0, 0.01))
        util = float(rng.choice(corners)) if rng.random() < 0.3 else float(rng.uniform(0, 2))
        if math.isnan(u) and math.isnan(util):
            continue
        s = PrintStepInfo(**{**base.__dict__, "fe_max_displacement": u, "fe_utilisation": util})
        t = print_reward(s, FE)
        assert all(math.isfinite(v) for v in t.as_dict().values()), (s, t)
        assert 0.0 <= t.total <= 1.0
        best = print_reward(fe_printed(0.0, 0.0), FE).total
        assert t.total <= best + 1e-12


def test_a_constant_structure_earns_the_same_whatever_the_action_repeats() -> None:
    """The FE factor depends on the structure only: repeating the same print onto the same structure pays the
    same; a structure beyond its limit pays no structure credit however often it is printed on."""
    same = [print_reward(fe_printed(0.0005, 0.01), FE).total for _ in range(5)]
    assert len(set(same)) == 1
    beyond = [print_reward(fe_printed(0.004, 0.01, height_gain=h), FE).structure for h in (0.01, 0.05, 0.5)]
    assert beyond == [0.0, 0.0, 0.0]


def test_bad_params() -> None:
    with pytest.raises(ValueError, match="deformation"):
        PrintRewardParams(deformation="beam")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="fe_displacement_limit"):
        PrintRewardParams(fe_displacement_limit=0.0)


def test_the_deflection_limit_grows_with_the_structure() -> None:
    """The fe preset's limit is h / 50 with a 2 mm floor: a 0.8 m NinjaFlex column that deflects 6 mm (the pilot's
    print-gated structures) keeps 5/8 of its structure credit, one that deflects 12 mm (the pilot's fe arm) a
    quarter, one at 16 mm none; a low structure keeps the 2 mm floor; a fixed limit (per-height 0) pays neither
    column anything."""
    assert fe_limit(fe_printed(0.0, 0.0, height_after=0.8)) == pytest.approx(0.016)
    assert fe_limit(fe_printed(0.0, 0.0, height_after=0.05)) == pytest.approx(0.002)
    assert fe_limit(fe_printed(0.0, 0.0, height_after=math.nan)) == pytest.approx(0.002)
    assert fe_factor(fe_printed(0.006, 0.01, height_after=0.8)) == pytest.approx(0.625)
    assert fe_factor(fe_printed(0.012, 0.01, height_after=0.8)) == pytest.approx(0.25)
    assert fe_factor(fe_printed(0.016, 0.01, height_after=0.8)) == 0.0
    fixed = PrintRewardParams(proximity_when="printable", deformation="fe")
    assert fe_factor(fe_printed(0.006, 0.01, height_after=0.8), fixed) == 0.0
    # the same deflection on a lower structure is further over its limit
    assert fe_factor(fe_printed(0.004, 0.0, height_after=0.8)) > fe_factor(fe_printed(0.004, 0.0, height_after=0.5))
    with pytest.raises(ValueError, match="fe_displacement_per_height"):
        PrintRewardParams(fe_displacement_per_height=-0.01)
