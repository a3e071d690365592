"""The manager supervises and does not simulate: it validates a call's args against the scenes' light specs
without importing pybullet or the geometry stack."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from instance_manager.api.routes.instances import check_args
from instance_manager.config import Settings
from instance_manager.supervisor import Supervisor
from services.errors import InvalidInput, NotFound

ROOT = Path(__file__).resolve().parents[2]

ENGINES = ("pybullet", "trimesh", "manifold3d", "simulation.sim", "simulation.planning",
           "simulation.worker.scenes.block_stacking", "simulation.worker.scenes.block_drop",
           "simulation.worker.scenes.printing", "simulation.state", "geometry_service")


def _engines_loaded(tmp_path: Path, first: str = "") -> list[str]:
    """The engine modules loaded in a fresh interpreter after ``first``, building the manager's app, listing its
    scenes and validating args of the built-in scenes through the manager's own check."""
    code = textwrap.dedent(f"""
        import sys
        {first}
        from instance_manager.api.routes.instances import check_args
        from instance_manager.config import Settings
        from instance_manager.main import create_app
        from services.errors import InvalidInput

        app = create_app(Settings(data_dir={str(tmp_path)!r}))
        sup = app.state.supervisor
        assert len(sup.describe_scenes()["scenes"]) == 3
        check_args("block_stacking", sup.scene_spec("block_stacking"), "act", {{"action": [0.1] * 6}})
        check_args("printing", sup.scene_spec("printing"), "act", {{"action": [0.1] * 7}})
        check_args("block_drop", sup.scene_spec("block_drop"), "drop", {{"pose": {{"position": [0, 0, 0.1]}}}})
        try:
            check_args("block_stacking", sup.scene_spec("block_stacking"), "act", {{"action": [0.1] * 5}})
        except InvalidInput:
            pass
        else:
            raise AssertionError("five values passed")
        engines = {ENGINES!r}
        loaded = sorted(m for m in sys.modules if any(m == e or m.startswith(e + ".") for e in engines))
        print("LOADED", " ".join(loaded))
    """)
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.split("LOADED", 1)[1].split()


def test_the_manager_validates_args_without_loading_an_engine(tmp_path: Path) -> None:
    assert _engines_loaded(tmp_path) == []


def test_the_engine_check_sees_a_scene_module(tmp_path: Path) -> None:
    assert "pybullet" in _engines_loaded(tmp_path, "import simulation.worker.scenes.block_stacking")


@pytest.fixture(scope="module")
def sup() -> Supervisor:
    return Supervisor(Settings())


@pytest.mark.parametrize(("scene", "command", "args"), [
    ("block_stacking", "act", {"action": [0.0] * 6}),
    ("block_stacking", "reset", {"seed": 3}),
    ("block_stacking", "reset", {}),
    ("block_stacking", "ping", {}),
    ("block_drop", "drop", {"pose": {"position": [0, 0, 0.1]}, "max_time_s": 1.0}),
    ("block_drop", "screenshot", {"width": 64, "name": "a_1"}),
])
def test_good_args_pass(sup: Supervisor, scene: str, command: str, args: dict) -> None:
    check_args(scene, sup.scene_spec(scene), command, args)


@pytest.mark.parametrize(("scene", "command", "args"), [
    ("block_stacking", "act", {"action": [0.0] * 7}),
    ("block_stacking", "act", {"action": ["0"] * 6}),  # strict: no string coercion
    ("block_stacking", "reset", {"seed": False}),  # strict: false is no seed
    ("block_stacking", "reset", {"seed": -1}),
    ("block_stacking", "state", {"x": 1}),
    ("block_drop", "drop", {"pose": {"position": [0, 0]}}),
    ("block_drop", "screenshot", {"name": "/etc/passwd"}),
])
def test_bad_args_are_refused(sup: Supervisor, scene: str, command: str, args: dict) -> None:
    with pytest.raises(InvalidInput) as err:
        check_args(scene, sup.scene_spec(scene), command, args)
    assert err.value.code == "invalid_args"


def test_unknown_command_and_scene(sup: Supervisor) -> None:
    with pytest.raises(NotFound) as err:
        check_args("block_drop", sup.scene_spec("block_drop"), "act", {})
    assert err.value.code == "unknown_command"
    with pytest.raises(NotFound) as err:
        sup.scene_spec("welding")
    assert err.value.code == "unknown_scene"
