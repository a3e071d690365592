"""What was built, as structures (``simulation.sim.components``): contacts, on blocks or on the table, inside the
field, the tallest structure -- against boxes whose answers follow by hand."""

from __future__ import annotations

import manifold3d as m3d
import numpy as np
import pytest

from geometry_service.lib.mesh import box
from simulation.sim.components import Contacts

FIELD_C, FIELD_S = (-0.75, 0.0), (0.5, 0.5)


def at(x: float, y: float, z: float, size: tuple[float, float, float] = (0.09, 0.09, 0.09)) -> m3d.Manifold:
    frame = np.eye(4)
    frame[:3, 3] = [x, y, z]
    return box(size, frame)


def test_a_column_on_a_block_is_on_the_structure_and_the_tallest() -> None:
    c = Contacts.start([at(-0.8, 0.0, 0.045)], FIELD_C, FIELD_S)
    segments = [at(-0.8, 0.0, 0.045 + 0.089 * k) for k in (1, 2)]  # 1 mm into what they stand on
    for s in segments:
        c.add_segment(s)
    m = c.measures(segments)
    assert (m.segments_on_structure, m.segments_on_table, m.tallest_segments, m.tallest_on_block) == (2, 0, 2, True)
    assert m.tallest_height == pytest.approx(0.045 + 0.089 * 2 + 0.045)
    assert m.outside_share == 0.0
    assert m.block_tops[0] == pytest.approx((-0.8, 0.0, m.tallest_height))  # the top's centre, not a corner


def test_a_column_beside_a_block_on_the_table_is_apart() -> None:
    c = Contacts.start([at(-0.8, 0.0, 0.045)], FIELD_C, FIELD_S)
    # 1 cm of air to the block, standing 1 mm into the table slab (no part): a structure of its own
    segments = [at(-0.7, 0.0, 0.044), at(-0.7, 0.0, 0.044 + 0.089)]
    for s in segments:
        c.add_segment(s)
    m = c.measures(segments)
    assert (m.segments_on_structure, m.segments_on_table) == (0, 2)
    assert m.tallest_segments == 2 and not m.tallest_on_block
    assert m.block_tops[0] == pytest.approx((-0.8, 0.0, 0.09))


def test_what_lies_outside_the_field_counts_for_nothing() -> None:
    c = Contacts.start([], FIELD_C, FIELD_S)
    # centred on the field's edge x = -0.5: half of it outside, and a column entirely outside, taller
    half = at(-0.5, 0.0, 0.045)
    out1, out2 = at(-0.4, 0.2, 0.045), at(-0.4, 0.2, 0.134)
    c.add_segment(half)
    assert c.measures([half]).segment_outside_share == pytest.approx(0.5, rel=1e-6)  # the last print's share
    for s in (out1, out2):
        c.add_segment(s)
    m = c.measures([half, out1, out2])
    assert m.segment_outside_share == pytest.approx(1.0)
    assert m.volume_inside == pytest.approx(0.09 ** 3 / 2, rel=1e-6)
    assert m.outside_share == pytest.approx(2.5 / 3, rel=1e-6)
    # the tallest structure inside is the half segment (the taller column is outside)
    assert m.tallest_height == pytest.approx(0.09) and m.tallest_segments == 1
    # its covered area: no overhang, so none
    assert m.tallest_covered_area == pytest.approx(0.0, abs=1e-9)


def test_a_segment_printed_on_a_sagged_column_is_connected_to_it() -> None:
    """The contact is tested against the column as it is when the next segment is printed: a top that sagged 2 cm
    sideways is where the next segment lands (against the column as printed it would not overlap at all)."""
    c = Contacts.start([at(-0.8, 0.0, 0.045)], FIELD_C, FIELD_S)
    first = at(-0.8, 0.0, 0.134)
    c.add_segment(first)
    sagged = at(-0.7, 0.0, 0.134)  # 10 cm aside now (a large sag, so that it no longer meets where it was)
    on_top = at(-0.7, 0.0, 0.223)
    c.add_segment(on_top)  # tested against the column as printed: no contact
    assert c.measures([sagged, on_top]).segments_on_table == 1
    c2 = Contacts.start([at(-0.8, 0.0, 0.045)], FIELD_C, FIELD_S)
    c2.add_segment(first)
    c2.add_segment(on_top, [sagged])
    m = c2.measures([sagged, on_top])
    assert (m.segments_on_structure, m.segments_on_table, m.tallest_segments) == (2, 0, 2)
    with pytest.raises(ValueError, match="expected 2 earlier segment solids, got 0"):
        c2.add_segment(on_top, [])


def test_the_measures_follow_the_solids_now() -> None:
    c = Contacts.start([at(-0.8, 0.0, 0.045)], FIELD_C, FIELD_S)
    seg = at(-0.8, 0.0, 0.134)
    c.add_segment(seg)
    sagged = at(-0.8, 0.0, 0.124)  # 1 cm lower after deformation
    assert c.measures([sagged]).tallest_height == pytest.approx(0.169)
    with pytest.raises(ValueError, match="expected 1 segment solids, got 0"):
        c.measures([])


def test_a_component_whose_solids_stayed_is_not_measured_again_and_the_measures_are_the_same(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 34: two columns on two blocks grown in turn; after every print the measures equal those of the same
    contacts measured afresh; the column not printed on is taken from the last measures, one that moved is not."""
    import dataclasses

    c = Contacts.start([at(-0.85, -0.1, 0.045), at(-0.65, 0.1, 0.045)], FIELD_C, FIELD_S)
    calls: list[int] = []
    measure = Contacts._measure_component
    monkeypatch.setattr(Contacts, "_measure_component",
                        lambda self, solids, has_block: calls.append(len(solids)) or measure(self, solids, has_block))
    now: list[m3d.Manifold] = []
    for k in range(6):
        x, y = (-0.85, -0.1) if k % 2 == 0 else (-0.65, 0.1)
        seg = at(x, y, 0.045 + 0.089 * (k // 2 + 1))
        c.add_segment(seg, now)
        now.append(seg)
        calls.clear()
        got = c.measures(now)
        assert len(calls) == (2 if k == 0 else 1)  # the other column's component came from the last measures
        fresh = dataclasses.replace(c)  # the same parts, nothing measured yet
        assert not fresh._measured
        assert fresh.measures(now) == got
        assert got.block_tops[k % 2][2] == pytest.approx(0.09 + 0.089 * (k // 2 + 1))
    calls.clear()
    now[0] = at(-0.85, -0.1, 0.134 - 0.01)  # the first column's lowest segment sagged: that column is measured again
    got = c.measures(now)
    assert calls == [4]  # its block and its 3 segments, the other column from the last measures
    assert dataclasses.replace(c).measures(now) == got
