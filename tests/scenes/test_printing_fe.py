"""The ``printing`` scene's FE measures (``fe_analysis``): reported beside the PBD ones after every print, repeated
by acts that print nothing, absent by default. Real scenes (pybullet, the geometry library, scikit-fem)."""

from __future__ import annotations

from pathlib import Path

import pytest

from simulation.sim.printing_cell import action_into
from simulation.sim.structure_fe import FE_KEYS
from simulation.worker.scenes.printing import ActArgs, PrintingConfig, PrintingScene, ResetArgs


def make(tmp_path: Path, **cfg: object) -> PrintingScene:
    base: dict[str, object] = {"encoder": "none", "material": "ninjaflex", "action_mode": "pose",
                               "pose_height": "structure", "initial_blocks": (1, 1), "volume_height": 0.1}
    base.update(cfg)
    return PrintingScene(PrintingConfig(**base), tmp_path)  # type: ignore[arg-type]


def test_fe_measures_follow_the_prints(tmp_path: Path) -> None:
    s = make(tmp_path, fe_analysis=True, seed_on_table=False)  # so that an action over the table prints nothing
    r = s.reset(ResetArgs(seed=3))
    assert r["fe_max_displacement"] == 0.0  # only the blocks: held
    x, y, _ = r["blocks"][0]["position"]
    on = s.act(ActArgs(action=action_into(s.cfg, x, y, 0.01)))
    assert on["printable"] and set(FE_KEYS) <= set(on)
    # a 9 cm NinjaFlex cube on a block sags by micrometres (beam theory: its weight over E A gives ~0.4 um)
    assert 0.0 < on["fe_max_displacement"] < 5e-5
    over = s.act(ActArgs(action=action_into(s.cfg, x + 0.07, y, 0.01)))  # over the edge: the new segment overhangs
    assert over["printable"] and over["segment_count"] == 2
    assert over["fe_max_displacement"] > 2 * on["fe_max_displacement"]
    assert 0.0 < over["fe_utilisation"] < 1.0
    nothing = s.act(ActArgs(action=action_into(s.cfg, x + 0.3, y + 0.3, 0.01)))  # over the bare table
    s.close()
    assert not nothing["printable"]
    assert {k: nothing[k] for k in FE_KEYS} == {k: over[k] for k in FE_KEYS}


def test_off_by_default_and_rigid_skips_it(tmp_path: Path) -> None:
    s = make(tmp_path)
    r = s.reset(ResetArgs(seed=3))
    x, y, _ = r["blocks"][0]["position"]
    assert "fe_max_displacement" not in s.act(ActArgs(action=action_into(s.cfg, x, y, 0.01)))
    s.close()
    rigid = make(tmp_path, material="rigid", fe_analysis=True)
    r = rigid.reset(ResetArgs(seed=3))
    out = rigid.act(ActArgs(action=action_into(rigid.cfg, *r["blocks"][0]["position"][:2], 0.01)))
    rigid.close()
    assert out["printable"] and out["fe_max_displacement"] == 0.0 and out["fe_utilisation"] == 0.0


def test_fe_spacing_is_checked() -> None:
    with pytest.raises(ValueError, match="fe_spacing"):
        PrintingConfig(fe_spacing=0.001)


def two_segments(tmp_path: Path) -> PrintingScene:
    """A scene after two prints on the first block of seed 3, the second 7 cm off it (an overhang)."""
    s = make(tmp_path)
    r = s.reset(ResetArgs(seed=3))
    x, y, _ = r["blocks"][0]["position"]
    s.act(ActArgs(action=action_into(s.cfg, x, y, 0.01)))
    s.act(ActArgs(action=action_into(s.cfg, x + 0.07, y, 0.01)))
    return s


def test_export_coloured_by_the_fe(tmp_path: Path) -> None:
    import numpy as np
    import trimesh

    s = two_segments(tmp_path)
    from simulation.worker.scenes.printing_spec import ExportArgs

    out = s.export(ExportArgs(format="glb", colour_by="displacement"))
    s.close()
    scene = trimesh.load(tmp_path / out["file"], file_type="glb")
    colours = np.asarray(scene.geometry["state"].visual.vertex_colors)
    assert "legend" in scene.geometry and len(np.unique(colours[:, :3], axis=0)) > 2  # not one flat colour
    assert scene.metadata["legend"]["quantity"] == "displacement" and scene.metadata["legend"]["max"] > 0


def test_a_screenshot_coloured_by_the_fe_has_its_colour_bar(tmp_path: Path) -> None:
    import numpy as np
    from PIL import Image

    from geometry_service.lib.colours import STOPS
    from simulation.worker.scenes.printing_spec import ScreenshotArgs

    s = two_segments(tmp_path)
    plain = np.asarray(Image.open(tmp_path / s.screenshot(ScreenshotArgs(width=200, height=160))["file"]))
    shot = np.asarray(Image.open(tmp_path / s.screenshot(ScreenshotArgs(width=200, height=160,
                                                                          colour_by="von_mises"))["file"]))
    s.close()
    top, bottom = shot[int(0.12 * 160), int(200 * 0.94)], shot[int(0.88 * 160) - 1, int(200 * 0.94)]
    assert np.abs(top.astype(int) - STOPS[-1]).max() <= 8  # the bar: highest colour on top, lowest at the bottom
    assert np.abs(bottom.astype(int) - STOPS[0]).max() <= 8
    assert not np.array_equal(plain, shot)
