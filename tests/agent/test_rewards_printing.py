"""Case B (3D printing): every term of both reward presets at the ends of its linear range and in between, the
gates (collision classes, unreachable, printable, toolpath_failed), gaming (negative gains, NaN/inf, adversarial
corners) and the reply parser on hand-built replies (values and base64 float16 observations, missing fields)."""

from __future__ import annotations

import base64
import dataclasses
import json
import math

import numpy as np
import pytest

from agent.envs import printing_api
from agent.envs.printing_api import (
    PrintStepInfo,
    decode_observation,
    encode_observation,
    parse_observation,
    parse_reset,
    parse_step,
)
from agent.rewards_printing import (
    FE,
    ORIGINAL,
    PAPER,
    PRESETS,
    PrintRewardParams,
    PrintRewardTerms,
    collision_stage,
    deformation_factor,
    distance_factor,
    make_print_reward_fn,
    print_reward,
    structure_ratio,
    tilt_factor,
)

DEG = math.pi / 180.0
SIZE = (0.1, 0.1, 0.05)  # x, y, z: segment height 5 cm, front face 0.1 * 0.05 = 0.005 m^2


def info(**kw: object) -> PrintStepInfo:
    """A free, reachable, unprintable pose far from the state, nozzle at 90 deg: every term 0 under PAPER."""
    base: dict = {
        "collision": "none",
        "reachable": True,
        "tcp_state_distance": 10.0,
        "tcp_tilt": math.pi / 2,
        "segment_size": SIZE,
    }
    base.update(kw)
    return PrintStepInfo(**base)


def printed(**kw: object) -> PrintStepInfo:
    """A printed segment that fills both structure ratios, without deformation (far away, tilted)."""
    base: dict = {"printable": True, "printability_ratio": 1.0, "printability_reason": "ok", "height_gain": 0.05,
                  "covered_area_gain": 0.005, "displacement_mean": 0.0}
    base.update(kw)
    return info(**base)


def terms_sum(t: PrintRewardTerms) -> float:
    return t.stage + t.proximity + t.printability + t.structure


# ------------------------------------------------------------------------------------------------ the factors
@pytest.mark.parametrize(("d", "expected"), [(-0.1, 1.0), (0.0, 1.0), (0.075, 0.75), (0.15, 0.5), (0.3, 0.0),
                                             (2.0, 0.0), (math.inf, 0.0), (math.nan, 0.0), (-math.inf, 0.0)])
def test_distance_factor_nearer_is_better(d: float, expected: float) -> None:
    assert distance_factor(d) == pytest.approx(expected)


@pytest.mark.parametrize(("tilt", "expected"), [(0.0, 1.0), (22.5 * DEG, 0.5), (-22.5 * DEG, 0.5), (45 * DEG, 0.0),
                                                (90 * DEG, 0.0), (math.nan, 0.0), (math.inf, 0.0)])
def test_tilt_factor_vertical_is_best(tilt: float, expected: float) -> None:
    assert tilt_factor(tilt) == pytest.approx(expected)


@pytest.mark.parametrize(("disp", "expected"), [(0.0, 1.0), (0.01, 0.5), (0.02, 0.0), (0.05, 0.0), (-0.01, 1.0),
                                                (math.nan, 0.0), (math.inf, 0.0)])
def test_deformation_factor(disp: float, expected: float) -> None:
    assert deformation_factor(disp) == pytest.approx(expected)


def test_structure_ratio_is_the_min_of_height_and_area() -> None:
    assert structure_ratio(printed()) == pytest.approx(1.0)
    assert structure_ratio(printed(height_gain=0.025)) == pytest.approx(0.5)  # height the smaller
    assert structure_ratio(printed(covered_area_gain=0.001)) == pytest.approx(0.2)  # area the smaller
    assert structure_ratio(printed(height_gain=0.0)) == 0.0  # a flat overhang: no credit by the min
    assert structure_ratio(printed(height_gain=0.5, covered_area_gain=0.05)) == pytest.approx(1.0)  # clipped
    assert structure_ratio(printed(), PrintRewardParams(structure_combine="max")) == pytest.approx(1.0)
    assert structure_ratio(printed(height_gain=0.0), PrintRewardParams(structure_combine="max")) == pytest.approx(1.0)
    assert structure_ratio(printed(height_gain=0.0), PrintRewardParams(structure_combine="mean")) == pytest.approx(0.5)


def test_segment_height_and_front_face() -> None:
    s = info(segment_size=(0.12, 0.08, 0.04))
    assert s.segment_height == pytest.approx(0.04)
    assert s.segment_front_face == pytest.approx(0.12 * 0.04)
    assert info(segment_size=()).segment_height == 0.0 and info(segment_size=()).segment_front_face == 0.0


# ------------------------------------------------------------------------------------------------ PAPER
@pytest.mark.parametrize("cls", ["self", "table", "walls_ceiling", "state", "something_new"])
def test_paper_collision_of_every_class_gives_nothing(cls: str) -> None:
    best = printed(collision=cls, reachable=False, tcp_state_distance=0.0, tcp_tilt=0.0)
    t = print_reward(best)
    assert t == PrintRewardTerms(total=0.0)


def test_paper_unreachable_gives_nothing() -> None:
    t = print_reward(printed(reachable=False, tcp_state_distance=0.0, tcp_tilt=0.0))
    assert t.total == 0.0 and t.proximity == 0.0 and t.structure == 0.0


@pytest.mark.parametrize(("d", "tilt", "expected"), [
    (0.0, 0.0, 0.4), (0.3, 0.0, 0.0), (0.0, 45 * DEG, 0.0), (0.15, 0.0, 0.2), (0.0, 22.5 * DEG, 0.2),
    (0.15, 22.5 * DEG, 0.1), (0.075, 0.0, 0.3), (1.0, 1.0, 0.0),
])
def test_paper_proximity_is_the_product_up_to_0_4(d: float, tilt: float, expected: float) -> None:
    t = print_reward(info(tcp_state_distance=d, tcp_tilt=tilt))
    assert t.proximity == pytest.approx(expected) and t.total == pytest.approx(expected)
    assert t.printability == 0.0 and t.structure == 0.0


def test_paper_proximity_mean_is_the_texts_sum() -> None:
    p = PrintRewardParams(proximity_combine="mean")
    assert print_reward(info(tcp_state_distance=0.0, tcp_tilt=math.pi / 2), p).proximity == pytest.approx(0.2)
    assert print_reward(info(tcp_state_distance=0.0, tcp_tilt=0.0), p).proximity == pytest.approx(0.4)


def test_paper_no_state_mesh_gives_no_distance_credit() -> None:
    t = print_reward(parse_step({"collision": "none", "reachable": True, "tcp_state_distance": None, "tcp_tilt": 0.0}))
    assert t.f_distance == 0.0 and t.proximity == 0.0 and t.f_tilt == 1.0


@pytest.mark.parametrize(("ratio", "expected"), [(0.0, 0.0), (0.5, 0.15), (1.0, 0.3), (1.7, 0.3), (-0.4, 0.0)])
def test_paper_printability_term(ratio: float, expected: float) -> None:
    t = print_reward(info(printable=True, printability_ratio=ratio))
    assert t.printability == pytest.approx(expected)


def test_paper_printability_pays_only_when_printable() -> None:
    # the scene says not printable but reports a ratio: nothing for it, and no structure credit
    t = print_reward(printed(printable=False, printability_reason="lateral_attachment"))
    assert t.printability == 0.0 and t.structure == 0.0 and t.f_printable == 0.0 and t.total == 0.0


def test_paper_toolpath_failed_is_not_printable() -> None:
    t = print_reward(printed(toolpath_failed=True))
    assert t.printability == 0.0 and t.structure == 0.0 and t.total == 0.0
    lenient = print_reward(printed(toolpath_failed=True), PrintRewardParams(toolpath_failed_is_unprintable=False))
    assert lenient.printability == pytest.approx(0.3) and lenient.structure == pytest.approx(0.3)


@pytest.mark.parametrize(("disp", "expected"), [(0.0, 0.3), (0.01, 0.15), (0.02, 0.0), (0.05, 0.0)])
def test_paper_structure_scaled_by_displacement(disp: float, expected: float) -> None:
    t = print_reward(printed(displacement_mean=disp))
    assert t.structure == pytest.approx(expected)
    assert t.printability == pytest.approx(0.3)
    assert t.total == pytest.approx(0.3 + expected)


def test_paper_structure_ends_and_middle() -> None:
    assert print_reward(printed(height_gain=0.0, covered_area_gain=0.0)).structure == 0.0
    assert print_reward(printed(height_gain=0.025, covered_area_gain=0.0025)).structure == pytest.approx(0.15)
    assert print_reward(printed(height_gain=0.025, covered_area_gain=0.0025,
                                displacement_mean=0.01)).structure == pytest.approx(0.075)


def test_paper_negative_gains_never_pay() -> None:
    base = print_reward(printed(height_gain=0.0, covered_area_gain=0.0))
    for dh, da in ((-0.05, 0.005), (0.05, -0.005), (-1.0, -1.0), (-math.inf, 0.005)):
        t = print_reward(printed(height_gain=dh, covered_area_gain=da))
        assert t.structure == 0.0 and t.total == pytest.approx(base.total)


def test_paper_bad_segment_size_gives_no_structure() -> None:
    for size in ((), (0.1, 0.1, 0.0), (0.0, 0.1, 0.05), (0.1, 0.1, -0.05), (math.nan, 0.1, 0.05)):
        assert print_reward(printed(segment_size=size)).structure == 0.0


def test_paper_best_action_is_one() -> None:
    t = print_reward(printed(tcp_state_distance=0.0, tcp_tilt=0.0))
    assert t.total == pytest.approx(1.0)
    assert (t.proximity, t.printability, t.structure) == pytest.approx((0.4, 0.3, 0.3))
    assert t.stage == 0.0


@pytest.mark.parametrize(("share", "paid"), [(0.0, 1.0), (0.25, 0.75), (0.5, 0.5), (1.0, 0.0), (-0.5, 1.0),
                                             (2.0, 0.0), (math.nan, 0.0), (math.inf, 0.0)])
def test_field_only_pays_a_print_for_its_share_inside_the_field(share: float, paid: float) -> None:
    """With field_only a print earns its printability, structure and (print-gated) proximity for the share of the
    segment inside the field; a bad share is the worst case; without it (the paper) the share changes nothing."""
    step = printed(tcp_state_distance=0.0, tcp_tilt=0.0, segment_outside_share=share)
    gated = PrintRewardParams(proximity_when="printable", field_only=True)
    t = print_reward(step, gated)
    assert (t.proximity, t.printability, t.structure) == pytest.approx((0.4 * paid, 0.3 * paid, 0.3 * paid))
    assert print_reward(step, PAPER).total == pytest.approx(1.0)
    assert print_reward(step, PrintRewardParams(proximity_when="printable")).total == pytest.approx(1.0)
    free = print_reward(step, PrintRewardParams(field_only=True))  # proximity for the pose: not a print's term
    assert free.proximity == pytest.approx(0.4) and free.printability == pytest.approx(0.3 * paid)
    orig = print_reward(step, PrintRewardParams(preset="original", field_only=True))
    assert orig.structure == pytest.approx(0.3 * paid) and orig.printability == pytest.approx(0.2 * paid)


def test_field_only_is_read_from_a_step_reply() -> None:
    """The scene's segment_outside_share reaches the step info (0 where a reply has none)."""
    reply = {"collision": "none", "reachable": True, "printable": True, "segment_outside_share": 0.4}
    assert parse_step(reply).segment_outside_share == pytest.approx(0.4)
    assert parse_step({"collision": "none"}).segment_outside_share == 0.0


# ------------------------------------------------------------------------------------------------ ORIGINAL
@pytest.mark.parametrize(("cls", "reachable", "expected"), [
    ("self", False, 0.0), ("table", False, 0.04), ("walls_ceiling", False, 0.08), ("state", False, 0.12),
    ("none", False, 0.16), (None, False, 0.16), ("none", True, 0.2), ("unknown_class", False, 0.0),
])
def test_original_collision_stages(cls: str | None, reachable: bool, expected: float) -> None:
    s = info(collision=cls, reachable=reachable)
    assert collision_stage(s) == pytest.approx(expected)
    # the best of everything else: a collided action still earns its stage only
    t = print_reward(printed(collision=cls, reachable=reachable, tcp_state_distance=0.0, tcp_tilt=0.0), ORIGINAL)
    if cls in (None, "none") and reachable:
        assert t.total == pytest.approx(1.0)
    else:
        assert t.total == pytest.approx(expected) and t.stage == pytest.approx(expected)
        assert (t.proximity, t.printability, t.structure) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize(("d", "tilt", "expected"), [
    (0.0, 0.0, 0.3), (0.3, 0.0, 0.0), (0.0, 45 * DEG, 0.0), (0.15, 0.0, 0.15), (0.15, 22.5 * DEG, 0.075),
])
def test_original_proximity(d: float, tilt: float, expected: float) -> None:
    t = print_reward(info(tcp_state_distance=d, tcp_tilt=tilt), ORIGINAL)
    assert t.proximity == pytest.approx(expected) and t.total == pytest.approx(0.2 + expected)


@pytest.mark.parametrize(("ratio", "expected"), [(0.0, 0.0), (0.5, 0.1), (1.0, 0.2), (3.0, 0.2), (math.nan, 0.0)])
def test_original_printability(ratio: float, expected: float) -> None:
    t = print_reward(info(printable=True, printability_ratio=ratio), ORIGINAL)
    assert t.printability == pytest.approx(expected)


@pytest.mark.parametrize(("dh", "da", "expected"), [
    (0.0, 0.0, 0.0), (0.09, 0.0, 0.3), (0.045, 0.0, 0.15), (0.0, 0.0081, 0.3), (0.0, 0.00405, 0.15),
    (0.045, 0.00405, 0.3), (0.03, 0.0027, 0.2), (1.0, 1.0, 0.3), (-0.09, 0.00405, 0.15), (0.045, -1.0, 0.15),
    (-1.0, -1.0, 0.0), (math.nan, 0.00405, 0.15),
])
def test_original_growth(dh: float, da: float, expected: float) -> None:
    t = print_reward(printed(height_gain=dh, covered_area_gain=da), ORIGINAL)
    assert t.structure == pytest.approx(expected)


def test_original_growth_gated_on_printable_and_has_no_deformation_factor() -> None:
    assert print_reward(printed(printable=False), ORIGINAL).structure == 0.0
    assert print_reward(printed(toolpath_failed=True), ORIGINAL).structure == 0.0
    assert print_reward(printed(toolpath_failed=True), ORIGINAL).printability == 0.0
    assert print_reward(printed(height_gain=0.09, displacement_mean=0.05), ORIGINAL).structure == pytest.approx(0.3)


# ------------------------------------------------------------------------------------------------ params, fns
def test_presets_and_factory() -> None:
    assert PRESETS == {"paper": PAPER, "original": ORIGINAL, "fe": FE}
    assert PAPER.preset == "paper" and ORIGINAL.preset == "original"
    assert PAPER.best_total == pytest.approx(1.0) and ORIGINAL.best_total == pytest.approx(1.0)
    s = printed(tcp_state_distance=0.0, tcp_tilt=0.0, height_gain=0.0)
    assert make_print_reward_fn("original")(s) == print_reward(s, ORIGINAL)
    assert make_print_reward_fn()(s) == print_reward(s, PAPER)
    fn = make_print_reward_fn(PrintRewardParams(w_prox=0.2, w_print=0.4, w_struct=0.4))
    assert fn(info(printable=True, printability_ratio=1.0)).printability == pytest.approx(0.4)
    with pytest.raises(ValueError, match="preset"):
        make_print_reward_fn("nope")
    assert set(print_reward(s).as_dict()) >= {"total", "stage", "proximity", "printability", "structure"}


@pytest.mark.parametrize("kw", [
    {"preset": "other"}, {"w_prox": 0.5}, {"w_print": -0.1}, {"prox_d_min": 0.3, "prox_d_max": 0.3},
    {"displacement_worst": 0.0}, {"tilt_max": math.nan}, {"stage_free": 0.3, "preset": "original"},
    {"proximity_combine": "sum"}, {"structure_combine": "product"},
])
def test_bad_params_are_refused(kw: dict) -> None:
    with pytest.raises(ValueError, match="expected"):
        PrintRewardParams(**kw)


def test_nan_and_inf_never_make_a_nan_reward() -> None:
    bad = (math.nan, math.inf, -math.inf)
    numeric = ("printability_ratio", "height_gain", "covered_area_gain", "displacement_mean", "tcp_state_distance",
               "tcp_tilt")
    for p in (PAPER, ORIGINAL):
        for name in numeric:
            for v in bad:
                t = print_reward(printed(**{"tcp_state_distance": 0.0, "tcp_tilt": 0.0, name: v}), p)
                assert all(math.isfinite(x) for x in t.as_dict().values()), (name, v, t)
                assert 0.0 <= t.total <= 1.0
                # the worst case for that term: never more than the clean best
                assert t.total <= print_reward(printed(tcp_state_distance=0.0, tcp_tilt=0.0), p).total + 1e-12
        t = print_reward(printed(segment_size=(math.nan, math.inf, math.nan), displacement_mean=math.nan), p)
        assert math.isfinite(t.total)


def _random_info(rng: np.random.Generator) -> PrintStepInfo:
    corners = (math.nan, math.inf, -math.inf, -1e9, -1.0, 0.0, 1e-12, 1.0, 1e9)

    def num(lo: float, hi: float) -> float:
        return float(rng.choice(corners)) if rng.random() < 0.3 else float(rng.uniform(lo, hi))

    size = tuple(num(0.0, 0.2) for _ in range(3)) if rng.random() < 0.9 else ()
    return PrintStepInfo(
        collision=rng.choice(np.array(["none", "none", "none", "self", "table", "walls_ceiling", "state", "x", ""],
                                      dtype=object)),
        reachable=bool(rng.random() < 0.8),
        printable=bool(rng.random() < 0.5),
        printability_ratio=num(-0.5, 1.5),
        toolpath_failed=bool(rng.random() < 0.1),
        segment_size=size,
        height_gain=num(-0.1, 0.2),
        covered_area_gain=num(-0.01, 0.02),
        displacement_mean=num(-0.01, 0.06),
        tcp_state_distance=num(-0.1, 1.0),
        tcp_tilt=num(-math.pi, math.pi),
    )


@pytest.mark.parametrize("params", [PAPER, ORIGINAL, PrintRewardParams(proximity_combine="mean",
                                                                         structure_combine="max")])
def test_total_bounded_and_terms_sum_over_random_infos(params: PrintRewardParams) -> None:
    rng = np.random.default_rng(2024)
    for _ in range(3000):
        s = _random_info(rng)
        t = print_reward(s, params)
        values = t.as_dict()
        assert all(math.isfinite(v) for v in values.values()), (s, t)
        assert 0.0 <= t.total <= 1.0, (s, t)
        assert t.total == pytest.approx(terms_sum(t), abs=1e-12)
        assert all(0.0 <= values[k] <= 1.0 for k in values if k.startswith("f_"))
        if s.collided:
            assert t.proximity == t.printability == t.structure == 0.0
            assert t.total == (0.0 if params.preset == "paper" else t.stage)


def test_corners_of_every_field() -> None:
    """Every combination of the extremes of the gates and gains stays in [0, 1] and pays the most at the best."""
    import itertools

    best = {p.preset: print_reward(printed(tcp_state_distance=0.0, tcp_tilt=0.0), p).total for p in (PAPER, ORIGINAL)}
    for printable, failed, dh, da, disp, d, tilt in itertools.product(
        (False, True), (False, True), (-1.0, 0.0, 1.0), (-1.0, 0.0, 1.0), (0.0, 1.0), (-1.0, 0.0, 9.0), (0.0, 3.0)
    ):
        s = info(printable=printable, printability_ratio=1.0, toolpath_failed=failed, height_gain=dh,
                 covered_area_gain=da, displacement_mean=disp, tcp_state_distance=d, tcp_tilt=tilt)
        for p in (PAPER, ORIGINAL):
            t = print_reward(s, p).total
            assert 0.0 <= t <= best[p.preset] + 1e-12


# ------------------------------------------------------------------------------------------------ the parser
def _reply(**kw: object) -> dict:
    reply: dict = {
        "action": [0.1, -0.2, 0.3, 0.0, 0.5, -1.0, 1.0],
        "clipped": True,
        "joints": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        "collision": "none",
        "collision_hits": [],
        "reachable": True,
        "plan": {"waypoints": 12},
        "printable": True,
        "printability_ratio": 0.75,
        "printability_reason": "ok",
        "toolpath_failed": False,
        "toolpath": {"waypoints": 240, "length_m": 3.5, "layers": 25, "print_time_s": 1800.0},
        "segment_volume": 4.0e-4,
        "segment_size": [0.1, 0.08, 0.05],
        "height_before": 0.1,
        "height_after": 0.15,
        "height_gain": 0.05,
        "covered_area_before": 0.0,
        "covered_area_after": 0.004,
        "covered_area_gain": 0.004,
        "displacement_mean": 0.003,
        "displacement_max": 0.006,
        "displacement_angle_max": 0.02,
        "tcp_state_distance": 0.04,
        "tcp_tilt": 0.1,
        "tcp_pose": {"position": [0.5, 0.0, 0.4], "quaternion": [1.0, 0.0, 0.0, 0.0]},
        "segment_count": 4,
        "highest_point": [0.5, 0.0, 0.15],
        "observation": {"encoder": "cae144", "shape": [144], "dtype": "float32",
                        "values": np.linspace(-1, 1, 144).tolist()},
        "time_s": {"p1": 0.01, "p2": 0.2, "pbd": 0.5},
    }
    reply.update(kw)
    return reply


def test_parse_step_maps_every_field() -> None:
    reply = json.loads(json.dumps(_reply()))  # what comes over the wire
    s = parse_step(reply)
    assert s.action == (0.1, -0.2, 0.3, 0.0, 0.5, -1.0, 1.0) and s.clipped
    assert s.joints == (0.1, 0.2, 0.3, 0.4, 0.5, 0.6)
    assert s.collision == "none" and s.collision_hits == () and s.reachable and not s.collided
    assert s.plan == {"waypoints": 12}
    assert s.printable and s.printability_ratio == 0.75 and s.printability_reason == "ok" and not s.toolpath_failed
    assert (s.toolpath_waypoints, s.toolpath_length_m, s.toolpath_layers, s.print_time_s) == (240, 3.5, 25, 1800.0)
    assert s.segment_volume == 4.0e-4 and s.segment_size == (0.1, 0.08, 0.05)
    assert s.segment_height == 0.05 and s.segment_front_face == pytest.approx(0.005)
    assert (s.height_before, s.height_after, s.height_gain) == (0.1, 0.15, 0.05)
    assert (s.covered_area_before, s.covered_area_after, s.covered_area_gain) == (0.0, 0.004, 0.004)
    assert (s.displacement_mean, s.displacement_max, s.displacement_angle_max) == (0.003, 0.006, 0.02)
    assert (s.tcp_state_distance, s.tcp_tilt) == (0.04, 0.1)
    assert s.tcp_pose == (0.5, 0.0, 0.4, 1.0, 0.0, 0.0, 0.0)
    assert s.segment_count == 4 and s.highest_point == (0.5, 0.0, 0.15)
    assert s.observation.dtype == np.float32 and s.observation.shape == (144,)
    assert s.observation[0] == -1.0 and s.observation[-1] == 1.0 and s.observation_encoder == "cae144"
    assert s.timings == {"p1": 0.01, "p2": 0.2, "pbd": 0.5}
    flat = s.as_info()
    assert "observation" not in flat and "timings" not in flat and flat["collided"] is False
    json.dumps(flat)  # JSON-able
    assert set(flat) >= {f.name for f in dataclasses.fields(s)} - {"observation", "observation_encoder", "timings",
                                                                    "plan"}


def test_parse_step_collided_and_unreachable() -> None:
    s = parse_step(_reply(collision="table", collision_hits=["table", "walls_ceiling"], reachable=False,
                          printable=False, printability_reason="not_evaluated"))
    assert s.collided and s.collision == "table" and s.collision_hits == ("table", "walls_ceiling")
    assert parse_step(_reply(reachable=False)).collided
    assert print_reward(parse_step(_reply(reachable=False)), ORIGINAL).total == pytest.approx(0.16)


def test_parse_step_missing_optional_fields() -> None:
    s = parse_step({"collision": "none"})
    assert s.observation.shape == (0,) and s.observation_encoder == ""
    assert s.tcp_state_distance == math.inf and s.tcp_tilt == math.inf
    assert not s.printable and s.printability_reason == "not_evaluated" and s.segment_size == ()
    assert s.toolpath_waypoints == 0 and s.timings == {} and s.tcp_pose == () and s.reachable
    assert print_reward(s).total == 0.0
    # a missing gain is after - before
    r = _reply()
    del r["height_gain"], r["covered_area_gain"], r["toolpath"], r["tcp_pose"]
    s = parse_step(r)
    assert s.height_gain == pytest.approx(0.05) and s.covered_area_gain == pytest.approx(0.004)
    assert s.toolpath_length_m == 0.0 and s.tcp_pose == ()
    # null values take the defaults, NaN passes through to the reward (which treats it)
    s = parse_step(_reply(tcp_state_distance=None, segment_count=None, displacement_mean=math.nan))
    assert s.tcp_state_distance == math.inf and s.segment_count == 0 and math.isnan(s.displacement_mean)
    assert math.isfinite(print_reward(s).total)


def test_parse_observation_values_and_base64_float16() -> None:
    grid = np.linspace(-0.5, 0.5, 4 * 4 * 4, dtype=np.float32).reshape(4, 4, 4)
    raw = base64.b64encode(grid.astype("<f2").tobytes()).decode("ascii")
    b64 = {"encoder": "sdf64", "shape": [4, 4, 4], "dtype": "float16", "base64": raw}
    arr = parse_observation({"observation": b64})
    assert arr.dtype == np.float32 and arr.shape == (64,)
    np.testing.assert_allclose(arr, grid.reshape(-1), atol=1e-3)
    assert np.array_equal(arr, grid.astype(np.float16).astype(np.float32).reshape(-1))
    vals = {"encoder": "sdf64", "shape": [4, 4, 4], "dtype": "float16",
            "values": grid.astype(np.float16).astype(float).reshape(-1).tolist()}
    assert np.array_equal(decode_observation(vals), arr)
    # the helper's two forms round-trip
    assert np.array_equal(decode_observation(encode_observation(grid, "sdf64")), arr)
    np.testing.assert_array_equal(decode_observation(encode_observation(grid, as_base64=False)), grid.reshape(-1))
    s = parse_step(_reply(observation=b64))
    assert s.observation.shape == (64,) and s.observation_encoder == "sdf64"
    r = parse_reset({"observation": b64, "height_after": 0.1, "covered_area_after": 0.002, "segment_count": 3,
                     "highest_point": [0.4, 0.1, 0.1], "blocks": [[0.4, 0.1, 0.05, 0.0]]})
    assert r.observation.shape == (64,) and (r.height, r.covered_area, r.segment_count) == (0.1, 0.002, 3)
    assert r.highest_point == (0.4, 0.1, 0.1) and r.blocks == ([0.4, 0.1, 0.05, 0.0],)


@pytest.mark.parametrize("obs", [
    {"shape": [3], "dtype": "float64", "values": [1.0, 2.0, 3.0]},  # unknown dtype
    {"shape": [4], "dtype": "float32", "values": [1.0, 2.0, 3.0]},  # count does not match the shape
    {"shape": [3], "dtype": "float16"},  # neither form
    {"shape": [1], "dtype": "float16", "values": [1.0], "base64": "AAA="},  # both forms
    {"shape": [2], "dtype": "float16", "base64": base64.b64encode(b"\x00\x3c").decode()},  # 1 value for shape 2
])
def test_parse_observation_refuses_bad_forms(obs: dict) -> None:
    with pytest.raises(ValueError, match="expected"):
        decode_observation(obs)


def test_parse_observation_needs_one() -> None:
    with pytest.raises(KeyError, match="observation"):
        parse_observation({"height_after": 0.0})


def test_names() -> None:
    p = printing_api
    assert (p.SCENE, p.SCENE_TARGET) == ("printing", "simulation.worker.scenes.printing:PrintingScene")
    assert (p.RESET_COMMAND, p.STEP_COMMAND, p.ACTION_ARG, p.SEED_ARG) == ("reset", "act", "action", "seed")
    assert p.SCREENSHOT_CONFIG_KEY == "screenshots" and p.ACTION_SIZE == 7
    assert p.COLLISION_CLASSES == ("self", "table", "walls_ceiling", "state")
    # every reply key of the brief is in FIELDS
    assert set(_reply()) - {"time_s"} <= set(p.FIELDS.values()) and p.FIELDS["timings"] == "time_s"


@pytest.mark.parametrize("preset", ["paper", "original"])
def test_proximity_only_with_a_printable_candidate(preset: str) -> None:
    """``proximity_when="printable"``: hovering upright next to the structure earns no proximity (the gaming found
    in case B's second smoke run); a print there keeps it."""
    free = PrintRewardParams(preset=preset)  # type: ignore[arg-type]
    strict = PrintRewardParams(preset=preset, proximity_when="printable")  # type: ignore[arg-type]
    hover = info(tcp_state_distance=0.0, tcp_tilt=0.0)
    assert print_reward(hover, free).proximity > 0.2
    assert print_reward(hover, strict).proximity == 0.0
    near_print = printed(tcp_state_distance=0.0, tcp_tilt=0.0)
    assert print_reward(near_print, strict).proximity == print_reward(near_print, free).proximity > 0.2
    with pytest.raises(ValueError, match="proximity_when"):
        PrintRewardParams(proximity_when="always")  # type: ignore[arg-type]


def test_a_mapping_of_fields_over_a_preset() -> None:
    """``reward={...}`` (JSON from ``--reward`` and run.json): fields over the paper's preset, a ``preset`` key picks
    the base; an unknown field or a bad value is refused with what was expected."""
    hover = info(tcp_state_distance=0.0, tcp_tilt=0.0)
    assert make_print_reward_fn({"proximity_when": "printable"})(hover).proximity == 0.0
    assert make_print_reward_fn({})(hover) == print_reward(hover, PAPER)
    orig = make_print_reward_fn({"preset": "original", "orig_w_prox": 0.2})(hover)
    assert orig.stage == pytest.approx(ORIGINAL.stage_free) and orig.proximity == pytest.approx(0.2)
    with pytest.raises(ValueError, match=r"expected reward fields among .*got \['w_proximity'\]"):
        make_print_reward_fn({"w_proximity": 0.1})
    with pytest.raises(ValueError, match="expected w_prox"):
        make_print_reward_fn({"w_prox": -1.0})


def test_the_env_takes_a_mapping() -> None:
    """The in-process printing env with ``reward={"proximity_when": "printable"}``: every collision-free step without
    a print earns no proximity, on the real scene (pose action: the nozzle within 45 deg of vertical over the
    field, so that the paper's proximity would pay for some of them)."""
    import gymnasium as gym

    import agent.envs  # noqa: F401

    config = {"initial_blocks": [1, 1], "encoder": "cp1", "material": "rigid", "action_mode": "pose"}
    env = gym.make("deepbuilder/PrintingLocal-v0", config=config, max_actions=12,
                   reward={"proximity_when": "printable"})
    try:
        env.reset(seed=3)
        env.action_space.seed(3)
        would_pay = 0  # free, unprinted steps the paper's "free" proximity pays for
        for _ in range(12):
            _, reward, _, _, inf = env.step(env.action_space.sample())
            terms = inf["reward_terms"]
            if not inf["collided"] and inf["reachable"] and not inf["printable"]:
                would_pay += terms["f_distance"] * terms["f_tilt"] > 0
                assert reward == 0.0 and terms["proximity"] == 0.0
        assert would_pay > 0
    finally:
        env.close()
