"""Reward shaping for 3D printing (case study B): a documented, replaceable function of the step info.

The scene measures; the client decides what is good. :func:`print_reward` turns one step's
:class:`~agent.envs.printing_api.PrintStepInfo` into a scalar in [0, 1] with one of two presets.

Shared factors (each in [0, 1])
-------------------------------
* distance factor ``f_d``: nearer TCP to the state mesh is better, linear: 1 at ``tcp_state_distance <= prox_d_min``
  (0.0 m), 0 at ``>= prox_d_max`` (0.3 m). Our choice of range: the paper prints none; 0.3 m is about two segment
  lengths, so the factor pays only for poses from which a candidate can reach the structure. No state mesh
  (distance ``inf``) gives 0.
* tilt factor ``f_t``: 1 with the nozzle vertical (``tcp_tilt = 0``), 0 at ``tilt_max`` = 45 deg (the paper's
  limit of printable layer tilt) and beyond, linear in between; the tilt's sign is ignored.
* printable: the scene's ``printable`` flag AND NOT ``toolpath_failed``. A candidate the scene calls printable but
  for which no tool path could be generated (the paper's ~5 % failures) cannot be printed: it earns neither the
  printability nor the structure term (our decision; ``toolpath_failed_is_unprintable=False`` pays it as the
  printability ratio alone would). The printability ratio is paid only for a printable action; an unprintable one
  earns 0 for it whatever ratio the scene reports.

``PAPER`` (default: the paper's section 3.2 text, "Reward shaping R3")
---------------------------------------------------------------------
::

    r = 0                                                      collision (any class) or unreachable pose
    r = w_prox * f_d * f_t + w_print * ratio + w_struct * s    otherwise (ratio, s: 0 unless printable)

* proximity, up to ``w_prox = 0.4`` ("a small reward of up to 0.4"): ``w_prox * f_d * f_t``. The paper's text
  calls the proximity ratio "the sum" of the distance and the orientation terms; we default to their PRODUCT
  (as the authors' code does, ``proximity x tilt factor``): a sum pays 0.2 for a vertical nozzle anywhere in the
  room, which a policy learns to collect without approaching the structure. ``proximity_combine="mean"`` gives
  the text's reading, ``w_prox * (f_d + f_t) / 2``. Proximity pays for every collision-free reachable pose (the
  paper); ``proximity_when="printable"`` pays it only with a printable candidate: without permission to seed a SAC
  policy learned to hover near the structure for proximity alone (bench/RESULTS.md, case B smoke run 2). Use it
  with ``gym.make(..., reward={"proximity_when": "printable"})`` or ``--reward '{"proximity_when": "printable"}'``.
* printability, up to ``w_print = 0.3``: ``w_print * printability_ratio`` (ratio clipped to [0, 1]).
* structure, up to ``w_struct = 0.3``, only when printable: ``s = clip(min(dh / h_seg, dA / A_face), 0, 1) * (1 -
  min(disp_mean / displacement_worst, 1))`` with ``dh = height_gain``, ``h_seg = segment_size[2]`` (the segment
  height: the most one action can add), ``dA = covered_area_gain``, ``A_face = segment_size[0] * segment_size[2]``
  (the candidate's front face, x times z: the most one action can add to the unsupported covered area) and
  ``displacement_worst = 0.02`` m (the paper: 2 cm mean segment displacement is the worst). The paper takes the
  minimum of the two ratios, so only a segment that both rises and overhangs earns it;
  ``structure_combine="max"`` or ``"mean"`` are the alternatives.
* The paper does not print how the 0.6 above the proximity is split between printability and structure:
  0.3 / 0.3 is our choice. Range: 0 to 0.4 + 0.3 + 0.3 = 1.

``ORIGINAL`` (the authors' code)
--------------------------------
::

    r = stage                                                  collision or unreachable
    r = 0.2 + 0.3 * f_d * f_t + 0.2 * ratio + 0.3 * g          free and reachable (ratio, g: 0 unless printable)
    g = min(1, max(dh, 0) / 90 mm + max(dA, 0) / 8100 mm^2)

* staged collision credit for the stage that failed. The original lists its stages as self / wall / table /
  state / combination (0 / 0.04 / 0.08 / 0.12 / 0.16). Our scene checks self, table, walls_ceiling, state and
  then P2 (path planning), and reports the FIRST hit; so we give the credit in OUR check order, each class one
  stage above the one checked before it: ``"self"`` 0, ``"table"`` 0.04, ``"walls_ceiling"`` 0.08, ``"state"``
  0.12, unreachable (no collision, but P2 found no path) 0.16, free and reachable 0.2. This swaps the original's
  wall and table credits: a pose that clears the table check has passed one more stage than one that hit the
  table, and the credit should say so. An unknown collision class gets the lowest credit (that of ``"self"``).
* the printability and growth terms are gated on printable as in ``PAPER`` (a non-printed candidate changes
  nothing, so its gains would be 0 anyway; the gate makes sure an inconsistent reply never pays). No deformation
  factor: the original code has none.
* Range: 0 to 0.2 + 0.3 + 0.2 + 0.3 = 1.

``FE`` (the ``fe`` preset, issue 31)
----------------------------------
``PAPER`` with proximity only with a print and the structure term's deformation factor from the finite-element
analysis of the structure after the print (the scene's ``fe_analysis``, :mod:`geometry_service.lib.fe`) instead of
the shape-matching displacement: ``f_def = 1 - min(max(u_max / u_limit, utilisation), 1)`` with ``u_max`` the
largest displacement of the structure under its own weight (m), ``utilisation`` its largest von Mises stress over
the material's strength and ``u_limit = max(fe_displacement_limit, fe_displacement_per_height * h)`` the
deflection limit, ``h`` the structure's height after the print (``height_after``): h / 50 with a 2 mm floor, a
limit that grows with the structure like a serviceability limit (span / 250 for steel and concrete; a soft
filament such as NinjaFlex, E about 12 MPa, gets a looser one). A structure at its deflection limit or its
strength earns no structure credit. Chosen by measurement (bench/RESULTS.md, "The FE reward beside the print-gated
one", 5 seeds x 200 plays): a fixed 2 mm limit paid nothing for any NinjaFlex column of 0.7-0.9 m (they deflect
6-14 mm); h / 100 cost 18 % of the tallest structure's height against the print-gated reward; h / 50 builds as tall
(1.05 of it) with less than half its median deflection. The PBD model is not
a structural measure: a 9 cm NinjaFlex cantilever sags 3-4 mm in it at any overhang (beam theory: 26 um at 9 cm,
7.7 mm at 45 cm), so its displacement measured attachment, not structure.

Gaming and bad values
---------------------
* Negative gains never pay: ``dh`` and ``dA`` are clipped at 0 (a structure that sinks or loses overhang earns
  what an unchanged one earns, not less, and never more).
* A NaN or inf anywhere is the worst case for its term: distance, tilt, ratio, gains or segment size non-finite
  -> that factor is 0; a non-finite mean displacement -> deformation factor 0 (no structure credit). A negative
  distance (TCP inside the mesh) counts as ``prox_d_min``; a negative displacement as 0. A segment size that is
  missing or not positive gives no structure ratio.
* ``field_only``: a print pays for the share of it inside the play field (``segment_outside_share`` from the scene);
  a share below 0 counts as 0, above 1 as 1, a non-finite one as all outside.
* :class:`PrintRewardParams` refuses constants whose best total exceeds 1 or that are negative or non-finite; the
  total is additionally clipped to [0, 1] (rounding), so it is always finite and within [0, 1].

To use another shaping, pass any ``Callable[[PrintStepInfo], PrintRewardTerms]`` as the env's ``reward_fn`` (or a
:class:`PrintRewardParams` with other constants via :func:`make_print_reward_fn`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any, Literal

from agent.envs.printing_api import NO_COLLISION, PrintStepInfo

Preset = Literal["paper", "original"]


@dataclass(frozen=True)
class PrintRewardParams:
    """Every constant of the case-B shaping; defaults are the ``PAPER`` preset (see the module doc)."""

    preset: Preset = "paper"
    # -- shared factors
    #: distance factor: 1 at <= prox_d_min, 0 at >= prox_d_max (m), linear in between
    prox_d_min: float = 0.0
    prox_d_max: float = 0.3
    #: tilt factor: 1 at 0, 0 at >= tilt_max (rad; 45 deg, the paper's printable limit)
    tilt_max: float = math.pi / 4
    #: a printable candidate without a tool path earns no printability and no structure credit
    toolpath_failed_is_unprintable: bool = True
    # -- PAPER
    w_prox: float = 0.4
    w_print: float = 0.3
    w_struct: float = 0.3
    #: mean segment displacement (m) at which the deformation factor reaches 0
    displacement_worst: float = 0.02
    #: how distance and tilt factors combine: product (authors' code, default) or mean (the text's "sum")
    proximity_combine: Literal["product", "mean"] = "product"
    #: how the height and area ratios combine: the paper's min, or max / mean
    structure_combine: Literal["min", "max", "mean"] = "min"
    #: when proximity pays (both presets): for every collision-free reachable pose (the paper, "free"), or only with
    #: a printable candidate ("printable"). Measured without permission to seed (bench/RESULTS.md, case B smoke run
    #: 2): with "free" a policy learned to hover near the structure, upright, printing no more than random
    proximity_when: Literal["free", "printable"] = "free"
    #: what the structure term's deformation factor measures (PAPER): "pbd", the shape-matching model's mean segment
    #: displacement (the paper), or "fe", the finite-element analysis of the structure after the print (the scene's
    #: fe_analysis): ``1 - min(max(fe_max_displacement / limit, fe_utilisation), 1)``, 0 for a structure at its
    #: deflection limit or its strength (:func:`fe_limit`)
    deformation: Literal["pbd", "fe"] = "pbd"
    #: the smallest deflection limit (m): the displacement at which an FE-analysed structure is at its limit however
    #: low it is (about span / 250 for a 45 cm overhang: a serviceability limit, not a failure)
    fe_displacement_limit: float = 0.002
    #: the deflection limit per metre of structure height (m/m): the limit is ``max(fe_displacement_limit,
    #: fe_displacement_per_height * height_after)``; 0 keeps the fixed limit
    fe_displacement_per_height: float = 0.0
    #: pay a print's terms (printability, structure, and proximity where it pays only with a print) for the share
    #: of the segment inside the play field (the scene's ``segment_outside_share``): a segment half outside earns
    #: half, one wholly outside nothing. False: a print pays wherever it stands (the paper). Issue 30: the learners
    #: that follow the blocks printed 21-29 % of their volume outside the field, leaning columns the paper's
    #: reward pays in full
    field_only: bool = False
    # -- ORIGINAL
    stage_self: float = 0.0
    stage_table: float = 0.04
    stage_walls_ceiling: float = 0.08
    stage_state: float = 0.12
    stage_unreachable: float = 0.16
    stage_free: float = 0.2
    orig_w_prox: float = 0.3
    orig_w_print: float = 0.2
    orig_w_struct: float = 0.3
    #: height gain (m) and covered-area gain (m^2) that together fill the growth term: 90 mm, 8100 mm^2
    orig_height_norm: float = 0.09
    orig_area_norm: float = 0.0081

    def __post_init__(self) -> None:
        if self.preset not in ("paper", "original"):
            raise ValueError(f"expected preset 'paper' or 'original', got {self.preset!r}")
        if self.proximity_combine not in ("product", "mean"):
            raise ValueError(f"expected proximity_combine 'product' or 'mean', got {self.proximity_combine!r}")
        if self.proximity_when not in ("free", "printable"):
            raise ValueError(f"expected proximity_when 'free' or 'printable', got {self.proximity_when!r}")
        if self.deformation not in ("pbd", "fe"):
            raise ValueError(f"expected deformation 'pbd' or 'fe', got {self.deformation!r}")
        if self.structure_combine not in ("min", "max", "mean"):
            raise ValueError(f"expected structure_combine 'min', 'max' or 'mean', got {self.structure_combine!r}")
        for f in fields(self):
            value = getattr(self, f.name)
            numeric = isinstance(value, int | float) and not isinstance(value, bool)
            if numeric and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"expected {f.name} finite and >= 0, got {value}")
        if self.prox_d_max <= self.prox_d_min:
            raise ValueError(f"expected prox_d_max > prox_d_min, got {self.prox_d_min}, {self.prox_d_max}")
        for name in ("tilt_max", "displacement_worst", "fe_displacement_limit", "orig_height_norm", "orig_area_norm"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"expected {name} > 0, got {getattr(self, name)}")
        if self.best_total > 1.0 + 1e-9:
            raise ValueError(f"expected the best total of preset {self.preset!r} <= 1, got {self.best_total}")

    @property
    def best_total(self) -> float:
        """The most one action can earn under the active preset (1.0 with the defaults)."""
        if self.preset == "paper":
            return self.w_prox + self.w_print + self.w_struct
        stages = (self.stage_self, self.stage_table, self.stage_walls_ceiling, self.stage_state,
                  self.stage_unreachable, self.stage_free)
        return max(max(stages), self.stage_free + self.orig_w_prox + self.orig_w_print + self.orig_w_struct)


PAPER = PrintRewardParams()
ORIGINAL = PrintRewardParams(preset="original")
#: the structure term on the FE analysis (issue 31), proximity only with a print (the print-gated reward it is
#: compared with is ``{"proximity_when": "printable"}``: the same but for the deformation factor)
FE = PrintRewardParams(proximity_when="printable", deformation="fe", fe_displacement_per_height=0.02)
PRESETS: dict[str, PrintRewardParams] = {"paper": PAPER, "original": ORIGINAL, "fe": FE}


@dataclass(frozen=True)
class PrintRewardTerms:
    """The reward of one step and its parts.

    ``total = stage + proximity + printability + structure`` (``stage`` is the ORIGINAL preset's collision-stage
    credit, 0 under PAPER). The ``f_*`` fields are the [0, 1] factors behind the terms, for logging; they are not
    summed. After a collision or an unreachable pose every field but ``stage`` (and ``total``) is 0.
    """

    total: float
    stage: float = 0.0
    proximity: float = 0.0
    printability: float = 0.0
    structure: float = 0.0
    f_distance: float = 0.0
    f_tilt: float = 0.0
    #: 1.0 when the action counted as printable, else 0.0
    f_printable: float = 0.0
    #: the structure ratio before the deformation factor (PAPER), or the growth ratio g (ORIGINAL)
    f_structure: float = 0.0
    #: 1 - min(mean displacement / displacement_worst, 1) (PAPER; with deformation "fe" the FE factor; 0 under
    #: ORIGINAL)
    f_deformation: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


PrintRewardFn = Callable[[PrintStepInfo], PrintRewardTerms]


# ------------------------------------------------------------------------------------------------ the factors
def _clip01(x: float) -> float:
    """``x`` in [0, 1]; a non-finite value is 0 (the worst case)."""
    return min(max(x, 0.0), 1.0) if math.isfinite(x) else 0.0


def _gain(x: float) -> float:
    """A gain that pays: >= 0; a negative or non-finite gain is 0."""
    return max(x, 0.0) if math.isfinite(x) else 0.0


def distance_factor(d: float, p: PrintRewardParams = PAPER) -> float:
    """1 at ``d <= prox_d_min``, 0 at ``d >= prox_d_max``, linear between; 0 for a non-finite ``d`` (m)."""
    if not math.isfinite(d):
        return 0.0
    clipped = min(max(d, p.prox_d_min), p.prox_d_max)
    return (p.prox_d_max - clipped) / (p.prox_d_max - p.prox_d_min)


def tilt_factor(tilt: float, p: PrintRewardParams = PAPER) -> float:
    """1 with the nozzle vertical, 0 at ``|tilt| >= tilt_max`` (rad), linear between; 0 for a non-finite tilt."""
    if not math.isfinite(tilt):
        return 0.0
    return 1.0 - min(abs(tilt), p.tilt_max) / p.tilt_max


def proximity_factor(info: PrintStepInfo, p: PrintRewardParams = PAPER) -> tuple[float, float, float]:
    """``(combined, f_distance, f_tilt)``: the proximity ratio in [0, 1] and its two factors."""
    fd = distance_factor(info.tcp_state_distance, p)
    ft = tilt_factor(info.tcp_tilt, p)
    combined = fd * ft if p.proximity_combine == "product" else 0.5 * (fd + ft)
    return combined, fd, ft


def counts_as_printable(info: PrintStepInfo, p: PrintRewardParams = PAPER) -> bool:
    """The scene's ``printable``, and not ``toolpath_failed`` (unless ``toolpath_failed_is_unprintable`` is off)."""
    return bool(info.printable) and not (p.toolpath_failed_is_unprintable and info.toolpath_failed)


def deformation_factor(displacement_mean: float, p: PrintRewardParams = PAPER) -> float:
    """``1 - min(displacement_mean / displacement_worst, 1)``; 0 for a non-finite displacement (m)."""
    if not math.isfinite(displacement_mean):
        return 0.0
    return 1.0 - min(max(displacement_mean, 0.0) / p.displacement_worst, 1.0)


def fe_limit(info: PrintStepInfo, p: PrintRewardParams = FE) -> float:
    """The deflection limit (m) of the structure after the print: ``max(fe_displacement_limit,
    fe_displacement_per_height * height_after)``; a non-finite or negative height gives the floor."""
    h = info.height_after if math.isfinite(info.height_after) else 0.0
    return max(p.fe_displacement_limit, p.fe_displacement_per_height * max(h, 0.0))


def fe_factor(info: PrintStepInfo, p: PrintRewardParams = FE) -> float:
    """``1 - min(max(fe_max_displacement / fe_limit, fe_utilisation), 1)``: 1 for a structure that
    does not move, 0 at its deflection limit or its strength (utilisation 1) and beyond; 0 for a non-finite or
    missing measure (raises when the scene does not report them at all: it needs ``fe_analysis``)."""
    u, util = info.fe_max_displacement, info.fe_utilisation
    if math.isnan(u) and math.isnan(util):
        raise ValueError("expected the scene's FE measures (fe_max_displacement, fe_utilisation) for the 'fe' "
                         "deformation, got none: configure the printing scene with fe_analysis: true")
    if not (math.isfinite(u) and math.isfinite(util)):
        return 0.0
    return 1.0 - min(max(max(u, 0.0) / fe_limit(info, p), max(util, 0.0)), 1.0)


def _ratio(gain: float, norm: float) -> float:
    """``max(gain, 0) / norm`` clipped to [0, 1]; 0 when the norm is missing, not positive or not finite."""
    if not (math.isfinite(norm) and norm > 0.0):
        return 0.0
    return _clip01(_gain(gain) / norm)


def structure_ratio(info: PrintStepInfo, p: PrintRewardParams = PAPER) -> float:
    """The paper's structural performance before deformation: ``min(dh / h_seg, dA / A_face)`` in [0, 1]."""
    rh = _ratio(info.height_gain, info.segment_height)
    ra = _ratio(info.covered_area_gain, info.segment_front_face)
    if p.structure_combine == "min":
        return min(rh, ra)
    if p.structure_combine == "max":
        return max(rh, ra)
    return 0.5 * (rh + ra)


def original_growth(info: PrintStepInfo, p: PrintRewardParams = ORIGINAL) -> float:
    """The authors' growth ratio ``min(1, dh / 90 mm + dA / 8100 mm^2)``, gains clipped at >= 0."""
    return min(1.0, _gain(info.height_gain) / p.orig_height_norm + _gain(info.covered_area_gain) / p.orig_area_norm)


def collision_stage(info: PrintStepInfo, p: PrintRewardParams = ORIGINAL) -> float:
    """The ORIGINAL preset's staged credit: which check the action failed (see the module doc)."""
    stages = {
        "self": p.stage_self,
        "table": p.stage_table,
        "walls_ceiling": p.stage_walls_ceiling,
        "state": p.stage_state,
    }
    if info.collision not in NO_COLLISION:
        lowest = min(p.stage_self, p.stage_table, p.stage_walls_ceiling, p.stage_state, p.stage_unreachable)
        return stages.get(str(info.collision).strip().lower(), lowest)
    return p.stage_unreachable if not info.reachable else p.stage_free


# ------------------------------------------------------------------------------------------------ the reward
def _bounded(terms: PrintRewardTerms) -> PrintRewardTerms:
    total = terms.total
    total = min(max(total, 0.0), 1.0) if math.isfinite(total) else 0.0
    return terms if total == terms.total else PrintRewardTerms(**{**terms.as_dict(), "total": total})


def _shared_terms(info: PrintStepInfo, p: PrintRewardParams, w_prox: float, w_print: float
                  ) -> tuple[bool, float, float, float, float, float]:
    """What both presets pay a collision-free pose: (printable, proximity, printability, f_distance, f_tilt, and
    the share of the print that pays, :func:`field_share`; 0 without a print)."""
    prox_ratio, fd, ft = proximity_factor(info, p)
    printable = counts_as_printable(info, p)
    inside = field_share(info, p) if printable else 0.0
    proximity = w_prox * prox_ratio * (inside if p.proximity_when == "printable" else 1.0) \
        if printable or p.proximity_when == "free" else 0.0
    printability = w_print * _clip01(info.printability_ratio) * inside
    return printable, proximity, printability, fd, ft, inside


def field_share(info: PrintStepInfo, p: PrintRewardParams = PAPER) -> float:
    """What of a print pays: 1, or with ``field_only`` the share of the segment inside the play field (a
    non-finite share counts as all outside)."""
    if not p.field_only:
        return 1.0
    share = info.segment_outside_share
    return 1.0 - min(max(share, 0.0), 1.0) if math.isfinite(share) else 0.0


def _paper(info: PrintStepInfo, p: PrintRewardParams) -> PrintRewardTerms:
    if info.collided:
        return PrintRewardTerms(total=0.0)
    printable, proximity, printability, fd, ft, inside = _shared_terms(info, p, p.w_prox, p.w_print)
    f_struct = structure_ratio(info, p) if printable else 0.0
    if not printable:
        f_def = 0.0
    elif p.deformation == "fe":
        f_def = fe_factor(info, p)
    else:
        f_def = deformation_factor(info.displacement_mean, p)
    structure = p.w_struct * f_struct * f_def * inside
    return PrintRewardTerms(
        total=proximity + printability + structure,
        proximity=proximity,
        printability=printability,
        structure=structure,
        f_distance=fd,
        f_tilt=ft,
        f_printable=float(printable),
        f_structure=f_struct,
        f_deformation=f_def,
    )


def _original(info: PrintStepInfo, p: PrintRewardParams) -> PrintRewardTerms:
    stage = collision_stage(info, p)
    if info.collided:
        return PrintRewardTerms(total=stage, stage=stage)
    printable, proximity, printability, fd, ft, inside = _shared_terms(info, p, p.orig_w_prox, p.orig_w_print)
    g = original_growth(info, p) if printable else 0.0
    structure = p.orig_w_struct * g * inside
    return PrintRewardTerms(
        total=stage + proximity + printability + structure,
        stage=stage,
        proximity=proximity,
        printability=printability,
        structure=structure,
        f_distance=fd,
        f_tilt=ft,
        f_printable=float(printable),
        f_structure=g,
    )


def print_reward(info: PrintStepInfo, params: PrintRewardParams = PAPER) -> PrintRewardTerms:
    """The reward of one print action under ``params.preset`` (see the module doc); always within [0, 1]."""
    terms = _paper(info, params) if params.preset == "paper" else _original(info, params)
    return _bounded(terms)


def make_print_reward_fn(params: PrintRewardParams | str | Mapping[str, Any] = PAPER) -> PrintRewardFn:
    """A reward function for a preset name (``"paper"``, ``"original"``), a mapping of :class:`PrintRewardParams`
    fields over a preset (``{"proximity_when": "printable"}``; a ``"preset"`` key picks the base, JSON-friendly for
    ``--reward`` and a run's ``run.json``) or other constants, e.g.
    ``make_print_reward_fn(PrintRewardParams(w_print=0.2, w_struct=0.4))``."""
    from agent.rewards import params_from

    p = params_from(params, PRESETS, PrintRewardParams)

    def fn(info: PrintStepInfo) -> PrintRewardTerms:
        return print_reward(info, p)

    return fn
