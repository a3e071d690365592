"""The shape-matching deformation model of case study B (simulation/sim/deformation.py): real settles."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import manifold3d as m3d
import numpy as np
import pytest
from scipy.spatial import cKDTree

from geometry_service.lib.booleans import PrintState
from geometry_service.lib.mesh import box
from geometry_service.lib.printability import evaluate
from geometry_service.lib.scenarios import random_blocks, random_supported_candidate
from simulation.sim import native, shape_matching
from simulation.sim.deformation import (
    MATERIALS,
    ClusterSystem,
    Material,
    particles_in_box,
    particles_in_solid,
    surface_probes,
)
from simulation.sim.shape_matching import POLAR_ITERATIONS, polar_rotation, quat_matrices

CUBE = (0.09, 0.09, 0.09)
SPACING = 0.01
NINJAFLEX = MATERIALS["ninjaflex"]


def frame(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [x, y, z]
    return t


def cantilever(material: Material, offset: float = 0.045, height: float = 0.135,
               native_path: bool = True) -> tuple[ClusterSystem, int]:
    """A 90 mm cube on a fixed 90 mm block (standing on z = 0), shifted sideways by ``offset``."""
    sys_ = ClusterSystem(material, native=native_path)
    sys_.add_fixed(particles_in_box(CUBE, frame(z=0.045), SPACING))
    seg = sys_.add_segment(particles_in_box(CUBE, frame(offset, 0.0, height), SPACING))
    return sys_, seg


def random_stack(material: Material, seed: int = 1, segments: int = 30, native_path: bool = True,
                 ) -> tuple[ClusterSystem, list]:
    """Random supported segments printed on 3 random blocks, each on the state as deformed so far."""
    rng = np.random.default_rng(seed)
    state = random_blocks(rng, 3)
    blocks = state.solid
    sys_ = ClusterSystem(material, native=native_path)
    for b in state.boxes:
        sys_.add_fixed(particles_in_box(b.size, b.frame, SPACING))
    solids: list[m3d.Manifold] = []
    ids: list[int] = []
    results = []
    for _ in range(50 * segments):
        if len(solids) == segments:
            break
        result = evaluate(state.solid, random_supported_candidate(rng, state))
        if not result.printable:
            continue
        solid = result.addition_world()
        solids.append(solid)
        ids.append(sys_.add_segment(particles_in_solid(solid, SPACING)))
        results.append(sys_.settle())
        moved = [s.transform(sys_.transform(i)[:3, :]) for s, i in zip(solids, ids, strict=True)]
        state = PrintState(m3d.Manifold.batch_boolean([blocks, *moved], m3d.OpType.Add))
    return sys_, results


def test_rigid_moves_nothing_on_a_cantilever() -> None:
    sys_, seg = cantilever(MATERIALS["rigid"])
    res = sys_.settle()
    d, angle = sys_.displacement(seg)
    assert res.rested and res.iterations == 0
    assert d < 1e-4 and angle < 1e-6
    assert np.abs(sys_.positions - sys_.rest_positions).max() < 1e-4


def test_ninjaflex_cantilever_sags_millimetres_and_rests() -> None:
    sys_, seg = cantilever(NINJAFLEX)
    assert sys_.links(seg) > 0
    res = sys_.settle()
    d, angle = sys_.displacement(seg)
    assert res.rested and res.rest_iteration is not None and res.rest_iteration <= 40
    assert 0.002 < d < 0.02
    assert math.radians(1.0) < angle < math.radians(15.0)
    drop = sys_.rest_positions[:, 2] - sys_.positions[:, 2]
    assert drop.max() > 0.003  # the free edge comes down by millimetres...
    assert (sys_.transform(seg)[:3, :3] @ [1.0, 0.0, 0.0])[2] < -0.01  # ...tipping out over the edge (+x)


def test_softer_material_sags_more() -> None:
    stiff, s1 = cantilever(NINJAFLEX)
    soft, s2 = cantilever(dataclasses.replace(NINJAFLEX, name="softer", stiffness=0.5))
    stiff.settle()
    soft.settle()
    assert soft.displacement(s2)[0] > 1.5 * stiff.displacement(s1)[0]


def test_fully_supported_segment_barely_moves() -> None:
    hang, s1 = cantilever(NINJAFLEX)
    sit, s2 = cantilever(NINJAFLEX, offset=0.0)
    hang.settle()
    res = sit.settle()
    d, angle = sit.displacement(s2)
    assert res.rested
    assert d < 0.001 and angle < math.radians(0.1)
    assert d < hang.displacement(s1)[0] / 4


def test_transform_carries_rest_particles_onto_their_positions() -> None:
    sys_, seg = cantilever(NINJAFLEX)
    sys_.settle()
    t = sys_.transform(seg)
    own = slice(len(sys_.positions) - 729, None)
    moved = sys_.rest_positions[own] @ t[:3, :3].T + t[:3, 3]
    assert np.allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-12) and np.linalg.det(t[:3, :3]) > 0
    assert np.sqrt(np.mean(np.sum((moved - sys_.positions[own]) ** 2, axis=1))) < 0.5e-3  # nearly rigid
    d, _ = sys_.displacement(seg)
    centre = sys_.rest_positions[own].mean(axis=0)
    assert np.linalg.norm(centre @ t[:3, :3].T + t[:3, 3] - centre) == pytest.approx(d, abs=1e-12)


def test_unlinked_segment_falls() -> None:
    sys_, seg = cantilever(NINJAFLEX, offset=0.0, height=0.5)  # 36 cm above the block: nothing within 15 mm
    assert sys_.links(seg) == 0
    res = sys_.settle()
    d, angle = sys_.displacement(seg)
    m = NINJAFLEX
    terminal = m.gravity * m.time_step / m.damping  # the speed of an iteration, before its damping
    assert not res.rested and res.max_speed == pytest.approx(terminal, rel=0.05)
    assert d > 0.1 and angle < 1e-9  # falls straight down, without turning
    assert np.allclose(sys_.displacements()[0], [d])


def test_surface_probes_find_a_contact_the_particles_miss() -> None:
    # 20 mm particles, 15 mm links: the cube's lowest particles are 18 mm above the block's highest ones, so that
    # its particles alone find nothing to link to although it stands on the block; probes on its surface do
    def on_block(probes: bool) -> tuple[ClusterSystem, int]:
        sys_ = ClusterSystem(NINJAFLEX)
        sys_.add_fixed(particles_in_box(CUBE, frame(z=0.045), 0.02))
        pts = particles_in_box(CUBE, frame(z=0.135), 0.02)
        extra = {"probes": surface_probes(box(CUBE, frame(z=0.135)), 0.01)} if probes else {}
        return sys_, sys_.add_segment(pts, link_distance=0.015, **extra)

    loose, s1 = on_block(False)
    held, s2 = on_block(True)
    assert loose.links(s1) == 0 and not loose.settle().rested
    assert held.links(s2) == 25  # the block's top layer of 5 x 5 particles, 9 mm under the cube's face
    res = held.settle()
    assert res.rested and held.displacement(s2)[0] < 0.002


def test_surface_probes_cover_the_surface() -> None:
    t = frame(0.1, -0.2, 0.3)
    solid = box(CUBE, t).rotate((10.0, 20.0, 30.0))
    probes = surface_probes(solid, 0.01)
    rng = np.random.default_rng(0)
    v, f = (np.asarray(a) for a in (solid.to_mesh().vert_properties, solid.to_mesh().tri_verts))
    tri = v[f.astype(np.int64)][:, :, :3]
    uv = rng.uniform(0, 1, (500, 2))
    uv = np.where(uv.sum(axis=1, keepdims=True) > 1, 1 - uv, uv)
    k = rng.integers(0, len(tri), 500)
    points = tri[k, 0] + uv[:, :1] * (tri[k, 1] - tri[k, 0]) + uv[:, 1:] * (tri[k, 2] - tri[k, 0])
    d, _ = cKDTree(probes).query(points)
    assert d.max() < 0.01  # every surface point within the spacing of a probe
    lo, hi = np.asarray(solid.bounding_box()).reshape(2, 3)
    assert np.all(probes >= lo - 1e-9) and np.all(probes <= hi + 1e-9)


def test_segment_carried_by_another_loads_it() -> None:
    sys_, first = cantilever(NINJAFLEX)
    sys_.settle()
    before = sys_.displacement(first)[0]
    second = sys_.add_segment(particles_in_box(CUBE, frame(0.09, 0.0, 0.22), SPACING))  # further out, on top
    res = sys_.settle()
    assert sys_.links(second) > 0 and res.rested
    assert sys_.displacement(first)[0] > before * 1.05  # the first segment carries (some of) the second
    d, angle = sys_.displacements()
    assert d.shape == angle.shape == (2,) and d[1] > d[0]


def test_weak_bond_is_reinforced_to_rest() -> None:
    def corner(material: Material) -> tuple[ClusterSystem, int]:  # a 90 mm cube on a 20 x 20 mm corner of a block
        sys_ = ClusterSystem(material)
        sys_.add_fixed(particles_in_box(CUBE, frame(z=0.045), SPACING))
        return sys_, sys_.add_segment(particles_in_box(CUBE, frame(0.07, 0.07, 0.135), SPACING))

    held, s1 = corner(NINJAFLEX)
    loose, s2 = corner(dataclasses.replace(NINJAFLEX, min_bond=0.0))
    r1, r2 = held.settle(), loose.settle()
    assert r1.rested and not r2.rested
    assert loose.displacement(s2)[0] > 2 * held.displacement(s1)[0]


def test_thirty_segment_random_stack_rests_after_every_attach() -> None:
    sys_, results = random_stack(NINJAFLEX)
    assert len(results) == 30
    assert all(r.rested for r in results), [r.rest_iteration for r in results]
    assert max(r.rest_iteration or 99 for r in results) <= 45
    d, angle = sys_.displacements()
    assert d.shape == (30,) and 0.0005 < d.mean() < 0.02  # the paper's worst average displacement: 2 cm
    assert d.max() < 0.05 and angle.max() < math.radians(20)
    assert np.isfinite(sys_.positions).all()


def test_same_inputs_same_result_bit_for_bit() -> None:
    for path in (True, False):
        a, sa = cantilever(NINJAFLEX, native_path=path)
        b, sb = cantilever(NINJAFLEX, native_path=path)
        ra, rb = a.settle(), b.settle()
        assert np.array_equal(a.positions, b.positions) and np.array_equal(ra.speeds, rb.speeds)
        assert a.displacement(sa) == b.displacement(sb)


@pytest.mark.skipif(native.load() is None, reason="no C compiler: only the numpy path exists")
def test_numpy_and_c_agree() -> None:
    c_sys, c_res = random_stack(NINJAFLEX, segments=6, native_path=True)
    np_sys, np_res = random_stack(NINJAFLEX, segments=6, native_path=False)
    assert c_res[0].native and not np_res[0].native
    assert np.abs(c_sys.positions - np_sys.positions).max() < 1e-9
    assert np.allclose([r.max_speed for r in c_res], [r.max_speed for r in np_res], rtol=0, atol=1e-9)


def test_without_a_compiler_the_numpy_path_runs(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("DEEPBUILDER_CACHE", str(tmp_path))  # nothing built there yet
    import services.native

    monkeypatch.setattr(services.native.shutil, "which", lambda name: None)
    monkeypatch.setattr(native, "_lib", None)
    monkeypatch.setattr(native, "_tried", False)
    assert native.load() is None
    auto, _ = cantilever(NINJAFLEX)
    ref, _ = cantilever(NINJAFLEX, native_path=False)
    res = auto.settle()
    ref.settle()
    assert not res.native and res.rested
    assert np.array_equal(auto.positions, ref.positions)


def test_polar_rotation_is_the_rotation_of_the_svd_and_never_a_reflection() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(200, 3, 3))
    quats = rng.normal(size=(100, 4))
    a[:100] = quat_matrices(quats / np.linalg.norm(quats, axis=1)[:, None]) + 0.2 * a[:100]  # near rotations
    a /= np.linalg.norm(a, axis=(1, 2))[:, None, None]
    q0 = np.tile([0.0, 0.0, 0.0, 1.0], (200, 1))
    r = quat_matrices(polar_rotation(a, q0, iterations=100))
    assert np.allclose(np.linalg.det(r), 1.0)
    u, _, vt = np.linalg.svd(a)
    proper = np.linalg.det(u @ vt) > 0
    assert proper.sum() > 50
    assert np.abs(r[proper] - (u @ vt)[proper]).max() < 1e-8
    flat = np.diag([1.0, 1.0, 0.0])[None]  # a planar cluster: still a rotation
    assert np.allclose(quat_matrices(polar_rotation(flat, q0[:1])), np.eye(3))


def test_polar_turns_per_iteration_are_enough(monkeypatch: pytest.MonkeyPatch) -> None:
    few, _ = cantilever(NINJAFLEX)
    few.settle()
    monkeypatch.setattr(shape_matching, "POLAR_ITERATIONS", 5 * POLAR_ITERATIONS)
    many, _ = cantilever(NINJAFLEX)
    many.settle()
    assert 0 < np.abs(few.positions - many.positions).max() < 1e-7


def test_particles_in_solid_samples_a_grid_inside() -> None:
    t = frame(0.1, -0.2, 0.045)
    assert np.allclose(particles_in_solid(box(CUBE, t), 0.015), particles_in_box(CUBE, t, 0.015))
    assert len(particles_in_box(CUBE, t, 0.015)) == 216
    turned = box(CUBE, t).rotate((0.0, 0.0, 30.0))
    pts = particles_in_solid(turned, SPACING)
    assert abs(len(pts) - 0.09**3 / SPACING**3) < 0.15 * 729
    centre = np.asarray(turned.bounding_box()).reshape(2, 3).mean(axis=0)
    assert np.linalg.norm(pts.mean(axis=0) - centre) < 0.003
    tiny = particles_in_solid(box((0.004, 0.004, 0.004)), 0.01)  # smaller than the spacing: still 8
    assert len(tiny) >= 8 and np.abs(tiny).max() < 0.002
    assert len(particles_in_box((0.001, 0.001, 0.001), np.eye(4), 0.05)) == 8


@pytest.mark.parametrize(("call", "expected"), [
    (lambda s: s.add_fixed(np.array([[0.0, np.nan, 0.0]] * 8)), "finite"),
    (lambda s: s.add_segment(np.zeros((8, 2))), "(n, 3)"),
    (lambda s: s.add_segment(np.zeros((0, 3))), "n >= 1"),
    (lambda s: s.add_segment([["a", "b", "c"]]), "(n, 3) floats"),
    (lambda s: s.add_segment(np.zeros((8, 3)), link_distance=-1.0), "link_distance"),
    (lambda s: s.displacement(7), "body id"),
    (lambda s: s.settle(-1), "iterations"),
    (lambda s: particles_in_box((0.09, 0.09), np.eye(4), 0.01), "size : (3,)"),
    (lambda s: particles_in_box(CUBE, np.eye(3), 0.01), "frame : (4, 4)"),
    (lambda s: particles_in_box(CUBE, np.eye(4), 0.0), "spacing > 0"),
    (lambda s: particles_in_solid(m3d.Manifold(), 0.01), "non-empty"),
    (lambda s: surface_probes(m3d.Manifold(), 0.01), "non-empty"),
    (lambda s: s.add_segment(np.zeros((8, 3)), probes=np.zeros((3, 2))), "probes : (n, 3)"),
    (lambda s: s.add_segment(np.zeros((8, 3)), probes=np.zeros((3, 3)), probe_distance=-1.0), "probe_distance"),
    (lambda s: Material("bad", stiffness=1.5), "stiffness in (0, 1]"),
    (lambda s: Material("bad", damping=float("nan")), "damping"),
])
def test_bad_input_raises_value_error_saying_what_was_expected(call, expected: str) -> None:
    with pytest.raises(ValueError, match="expected") as err:
        call(ClusterSystem(NINJAFLEX))
    assert expected in str(err.value) and "got" in str(err.value)


def test_a_creeping_segment_is_not_at_rest() -> None:
    """A cube held by 5 links creeps at a constant speed just under rest_speed (0.25 mm per settle): every settle
    says it is not at rest, while a cube on a block settles and says it is (issue 31)."""
    m = MATERIALS["ninjaflex"]
    t = np.eye(4)
    t[:3, 3] = [0.0, 0.0, 0.2]
    cube = particles_in_box((0.09, 0.09, 0.09), t, 0.02)
    s = ClusterSystem(m)
    s.add_fixed(np.array([[-0.045 + 0.02 * i, -0.045, 0.14] for i in range(5)]))
    c = s.add_segment(cube, link_distance=0.03)
    results = [s.settle() for _ in range(5)]
    assert s.links(c) == 5 and s.displacement(c)[0] > 1e-3  # it moved a millimetre over 5 settles
    assert all(r.max_speed < m.rest_speed for r in results)  # below the threshold every time ...
    assert not any(r.rested for r in results) and all(r.rest_iteration is None for r in results)  # ... but moving
    held = ClusterSystem(m)
    held.add_fixed(particles_in_box((0.09, 0.09, 0.09), np.eye(4), 0.02))
    above = np.eye(4)
    above[2, 3] = 0.09
    held.add_segment(particles_in_box((0.09, 0.09, 0.09), above, 0.02), link_distance=0.03)
    assert held.settle().rested


def _inside_grid_vectorised(solid: m3d.Manifold, lo: np.ndarray, hi: np.ndarray, spacing: float) -> np.ndarray:
    """The particle grid's inside test as it was before issue 34 (numpy per column)."""
    from simulation.sim.deformation import _grid

    xs, ys, zs = _grid(lo, hi - lo, spacing, 1)
    out: list[tuple[float, float, float]] = []
    for x in xs:
        for y in ys:
            hits = solid.ray_cast((x, y, hi[2] + 1.0), (x, y, lo[2] - 1.0))
            if not hits:
                continue
            hz = np.array([h.position[2] for h in hits])
            sign = np.sign([h.normal[2] for h in hits])
            order = np.argsort(-hz, kind="stable")
            hz, wind = hz[order], np.cumsum(sign[order])
            above = np.searchsorted(-hz, -zs, side="left")
            inside = np.where(above > 0, wind[np.maximum(above - 1, 0)], 0) > 0
            out.extend((x, y, z) for z in zs[inside])
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def test_the_particle_grid_in_python_floats_is_the_vectorised_one_bit_for_bit() -> None:
    """Issue 34: turned boxes, their unions and differences (holes, two parts), grown states, three spacings."""
    from geometry_service.lib.scenarios import grow_state
    from simulation.sim.deformation import _inside_grid

    rng = np.random.default_rng(34)
    solids = [grow_state(np.random.default_rng(s), segments=4).solid for s in range(2)]
    for _ in range(12):
        b = m3d.Manifold.cube(tuple(rng.uniform(0.01, 0.06, 3)), True).rotate(tuple(rng.uniform(0, 90, 3)))
        c = m3d.Manifold.cube(tuple(rng.uniform(0.01, 0.04, 3)), True).translate(tuple(rng.uniform(-0.03, 0.03, 3)))
        solids += [b, b + c] + ([] if (b - c).is_empty() else [b - c])
    points = 0
    for solid in solids:
        lo, hi = (np.asarray(v, dtype=np.float64) for v in np.asarray(solid.bounding_box()).reshape(2, 3))
        for h in (0.02, 0.01, 0.004):
            got, want = _inside_grid(solid, lo, hi, h), _inside_grid_vectorised(solid, lo, hi, h)
            assert got.shape == want.shape and got.dtype == want.dtype
            np.testing.assert_array_equal(got, want)
            points += len(got)
    assert points > 10_000
