"""The printing scene's SDF is updated where the state mesh changed (issue 34): a soft (deforming) structure printed
on, the observation's SDF against the SDF computed whole, and the segments the settle barely moved left as they were."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from simulation.state.grid import state_sdf
from simulation.worker.scenes.printing import ActArgs, PrintingConfig, PrintingScene, ResetArgs
from tests.support.print_poses import above_block, print_action


def test_prints_on_a_soft_structure_update_the_sdf_where_the_mesh_changed(tmp_path: Path) -> None:
    s = PrintingScene(PrintingConfig(encoder="cp4", material="ninjaflex", initial_blocks=(2, 2)),  # type: ignore[arg-type]
                      tmp_path)
    try:
        r = s.reset(ResetArgs(seed=3))
        cfg = s.cfg
        a, b = r["blocks"]
        steps = [above_block(cfg, a, overlap=0.01), above_block(cfg, b, overlap=0.01)]
        for act in steps:
            assert s.act(ActArgs(action=act))["printable"]
        x, y, _ = a["position"]
        third = s.act(ActArgs(action=print_action(cfg, x, y, s._before["height_after"] + 0.035)))
        assert third["printable"] and third["segment_count"] == 3
        stats = s._state_sdf.stats
        assert stats["path"] == "incremental", stats  # not computed whole...
        assert stats["dropped"] < 0.5 * len(s.structure.mesh()[1])  # ...the other block's column stayed as it was
        got = s._sdf()
        want = state_sdf(*s.structure.mesh(), s.grid)
        band = np.abs(want) <= 1.5 * s.grid.spacing.max()
        assert np.abs(got - want)[band].max() <= 1e-6 and np.array_equal(np.signbit(got), np.signbit(want))
        assert np.count_nonzero(np.abs(got - want) > 1e-6) <= 0.01 * got.size
        assert np.abs(got - want).max() <= 1e-3  # beyond the band: another triangle found, within the sweeps' error
    finally:
        s.close()


def test_an_encoder_that_reads_the_sdf_truncated_gets_the_band_alone(tmp_path: Path) -> None:
    import base64

    from geometry_service.lib.sdf import exact_signed_distance
    from simulation.worker.scenes.base import NoArgs

    s = PrintingScene(PrintingConfig(encoder="cae144", material="ninjaflex", initial_blocks=(2, 2)),  # type: ignore[arg-type]
                      tmp_path)
    try:
        t = s.encoder.truncation
        assert t is not None and s._state_sdf.truncation == t  # the weights file's clamp, chosen by the scene
        r = s.reset(ResetArgs(seed=3))
        cfg = s.cfg
        a, b = r["blocks"]
        for act in (above_block(cfg, a, overlap=0.01), above_block(cfg, b, overlap=0.01)):
            assert s.act(ActArgs(action=act))["printable"]
        x, y, _ = a["position"]
        third = s.act(ActArgs(action=print_action(cfg, x, y, s._before["height_after"] + 0.035)))
        assert third["printable"] and third["segment_count"] == 3
        stats = s._state_sdf.stats
        assert stats["path"] == "incremental" and stats["processed"] == 0, stats  # the band only, nothing propagated
        got = s._sdf()
        v, f = s.structure.mesh()
        ft = np.float32(t)
        want = np.clip(state_sdf(v, f, s.grid), -ft, ft)  # the whole SDF as the encoder clamps it
        assert np.array_equal(np.signbit(got), np.signbit(want)) and np.abs(got).max() <= ft
        near = np.flatnonzero((np.abs(got) < ft).ravel() | (np.abs(want) < ft).ravel())
        exact = np.clip(exact_signed_distance(s.grid.points()[near], v, f), -t, t)
        assert np.abs(got.ravel()[near] - exact).max() <= 1e-8  # exact within the clamp
        assert np.count_nonzero(got != want) <= 1e-3 * got.size  # the whole SDF's farther triangles, a few voxels
        held = np.abs(want.ravel()[near] - exact) <= 1e-8
        assert np.abs(got.ravel()[near] - want.ravel()[near])[held].max() <= 1e-8
        # the observation is the encoding of the whole SDF clamped (the few voxels above: float32 rounding's worth)
        z = np.asarray(third["observation"]["values"], dtype=np.float32)
        np.testing.assert_allclose(z, s.encoder.encode(want), atol=1e-4 * max(1.0, float(np.abs(z).max())))
        whole = s.sdf(NoArgs())  # the sdf command still gives the SDF itself, not clamped
        sdf = np.frombuffer(base64.b64decode(whole["base64"]), dtype="<f2").reshape(whole["shape"])
        np.testing.assert_array_equal(sdf, state_sdf(v, f, s.grid).astype("<f2"))
        assert np.abs(sdf).max() > 4 * t
    finally:
        s.close()


def test_cp4t_reads_the_truncated_sdf_and_cp4_the_whole(tmp_path: Path) -> None:
    """``cp4t``'s scene computes the band alone (its truncation, 3 voxels of the scene's grid) and observes its CP-4;
    ``cp4`` on the same prints keeps the whole SDF and its observation as before."""
    from simulation.state.encoders import make_encoder

    obs = {}
    for name in ("cp4t", "cp4"):
        s = PrintingScene(PrintingConfig(encoder=name, material="rigid", initial_blocks=(1, 1)),  # type: ignore[arg-type]
                          tmp_path / name)
        try:
            r = s.reset(ResetArgs(seed=5))
            act = s.act(ActArgs(action=above_block(s.cfg, r["blocks"][0], overlap=0.01)))
            assert act["printable"] and act["observation"]["encoder"] == name
            v, f = s.structure.mesh()
            whole = state_sdf(v, f, s.grid)
            t = s.encoder.truncation
            if name == "cp4t":
                assert t == pytest.approx(3 * s.grid.spacing.max()) and s._state_sdf.truncation == t
                got = s._sdf()
                assert np.abs(got).max() <= np.float32(t) < np.abs(whole).max()
                want = make_encoder("cp4t", s.cfg.sdf_shape, grid_bounds=s.grid.bounds).encode(whole)
            else:
                assert t is None and s._state_sdf.truncation is None
                want = make_encoder("cp4", s.cfg.sdf_shape).encode(whole)
            z = np.asarray(act["observation"]["values"], dtype=np.float32)
            np.testing.assert_allclose(z, want, atol=1e-4 * max(1.0, float(np.abs(z).max())))
            obs[name] = z
        finally:
            s.close()
    assert not np.allclose(obs["cp4t"], obs["cp4"], atol=1e-3)


def test_an_encoder_that_reads_the_whole_sdf_gets_it(tmp_path: Path) -> None:
    s = PrintingScene(PrintingConfig(encoder="cp4", material="rigid"), tmp_path)  # type: ignore[arg-type]
    try:
        assert s.encoder.truncation is None and s._state_sdf.truncation is None
        np.testing.assert_array_equal(s._sdf(), state_sdf(*s.structure.mesh(), s.grid))
    finally:
        s.close()
