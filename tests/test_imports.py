"""Imports point one way (ARCHITECTURE.md, "The parts"), read from the source with ``ast``.

The kit ``services`` <- every service and the simulation; ``simulation`` -> the kit and ``geometry_service.lib``;
``agent`` -> the kit and ``simulation`` (its in-process backend), never a service package; ``instance_manager`` ->
the kit and only the scenes' light specs of ``simulation`` (``simulation.worker.scenes.spec`` and ``*_spec``), which
import pydantic, the stdlib, the kit and each other only. Imports inside functions count as much as those at the top
of a module.
"""

from __future__ import annotations

import ast
import sys
from fnmatch import fnmatchcase
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SERVICE_PACKAGES = ("instance_manager", "geometry_service", "fieldbus_gateway")
#: the scene specs the manager may import (a ``*`` stands for one part of a dotted name)
SCENE_SPECS = ("simulation.worker.scenes.spec", "simulation.worker.scenes.*_spec")

# package -> module prefixes it must not import ("x" forbids x and x.*), and prefixes allowed inside those (a "*"
# matches within one part of the name)
RULES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "services": ((*SERVICE_PACKAGES, "agent", "simulation"), ()),
    # the simulation may use the geometry library in-process, never the geometry service's API or app
    "simulation": (("instance_manager", "fieldbus_gateway", "agent", "geometry_service"), ("geometry_service.lib",)),
    "agent": (SERVICE_PACKAGES, ()),
    # the manager supervises and does not simulate: it validates a call's args against the scenes' light specs
    "instance_manager": (("geometry_service", "fieldbus_gateway", "agent", "simulation"), SCENE_SPECS),
    "geometry_service": (("instance_manager", "fieldbus_gateway", "agent", "simulation"), ()),
    "fieldbus_gateway": (("instance_manager", "geometry_service", "agent", "simulation"), ()),
}


def imported_modules(source: str, module: str, *, is_package: bool = False) -> set[str]:
    """Every module ``source`` (the text of ``module``) imports; ``from a import b`` gives ``a`` and ``a.b``."""
    found: set[str] = set()
    package = module if is_package else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against this module's package
                parts = package.split(".")
                anchor = ".".join(parts[: len(parts) - node.level + 1])
                base = f"{anchor}.{base}" if base else anchor
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names if alias.name != "*")
    return found


def _matches(name: str, prefix: str) -> bool:
    if "*" in prefix:  # a pattern: the name or one of its parents matches it part by part
        parts, want = name.split("."), prefix.split(".")
        return len(parts) >= len(want) and all(fnmatchcase(p, w) for p, w in zip(parts, want, strict=False))
    return name == prefix or name.startswith(prefix + ".")


def violations(package: str, source: str, module: str, *, is_package: bool = False) -> list[str]:
    forbidden, allowed = RULES[package]
    bad = []
    for name in sorted(imported_modules(source, module, is_package=is_package)):
        if any(_matches(name, a) for a in allowed):
            continue
        # `from geometry_service import lib` names the package itself too: judge it by what it names
        if any(_matches(a, name) for a in allowed) and name in {a.split(".")[0] for a in allowed}:
            continue
        if any(_matches(name, f) for f in forbidden):
            bad.append(f"{module} imports {name}")
    return bad


def modules_of(package: str) -> list[tuple[Path, str, bool]]:
    out = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        is_package = rel.name == "__init__"
        parts = rel.parts[:-1] if is_package else rel.parts
        out.append((path, ".".join(parts), is_package))
    return out


@pytest.mark.parametrize("package", sorted(RULES))
def test_imports_point_one_way(package: str) -> None:
    modules = modules_of(package)
    assert modules, f"no modules found under {package}/"
    bad = [
        v for path, module, is_package in modules
        for v in violations(package, path.read_text(), module, is_package=is_package)
    ]
    assert not bad, "imports against the rules of ARCHITECTURE.md:\n" + "\n".join(bad)


@pytest.mark.parametrize(("package", "module", "source"), [
    ("services", "services.app", "import agent\n"),
    ("services", "services.app", "def f():\n    from simulation.worker.scenes import BUILTIN_SCENES\n"),
    ("services", "services.process", "from instance_manager import supervisor\n"),
    ("simulation", "simulation.worker.runtime", "from geometry_service.api.routes import printability\n"),
    ("simulation", "simulation.worker.runtime", "from geometry_service import main\n"),
    ("simulation", "simulation.sim.cell", "import fieldbus_gateway.client\n"),
    ("agent", "agent.envs.backends", "from instance_manager.models import CallRequest\n"),
    ("agent", "agent.envs.backends", "import geometry_service.lib.sdf\n"),
    ("instance_manager", "instance_manager.supervisor", "from simulation.worker.scenes import BUILTIN_SCENES\n"),
    ("instance_manager", "instance_manager.instance", "from simulation.worker.scenes.base import Scene\n"),
    ("instance_manager", "instance_manager.supervisor", "import simulation.worker.scenes.block_stacking\n"),
    ("instance_manager", "instance_manager.api.routes.instances",
     "def f():\n    from simulation.worker.scenes.block_drop import DropArgs\n"),
    ("instance_manager", "instance_manager.supervisor", "from simulation.sim.cell_spec import CellSpec\n"),
    ("instance_manager", "instance_manager.supervisor", "import simulation.worker.scenes.printing.cell_spec\n"),
    ("instance_manager", "instance_manager.supervisor", "from simulation.worker import runtime\n"),
])
def test_a_wrong_import_is_caught(package: str, module: str, source: str) -> None:
    assert violations(package, source, module), f"{source!r} in {module} should break the rules"


@pytest.mark.parametrize(("package", "module", "source"), [
    ("simulation", "simulation.worker.scenes.printing", "from geometry_service.lib import toolpath\n"),
    ("simulation", "simulation.worker.scenes.printing", "from geometry_service import lib\n"),
    ("simulation", "simulation.sim.cell", "from services.errors import InvalidInput\nfrom . import world\n"),
    ("agent", "agent.envs.backends", "from simulation.worker.scenes import load_scene_class\n"),
    ("instance_manager", "instance_manager.supervisor", "from simulation.worker.scenes.spec import SceneSpec\n"),
    ("instance_manager", "instance_manager.supervisor",
     "from simulation.worker.scenes.block_stacking_spec import ActArgs\nimport simulation.worker.scenes.spec\n"),
])
def test_an_allowed_import_passes(package: str, module: str, source: str) -> None:
    assert violations(package, source, module) == []


def test_relative_imports_are_resolved() -> None:
    assert "services.errors" in imported_modules("from ..errors import X\n", "services.protocol.x")
    assert "agent.envs.rewards" in imported_modules("from . import rewards\n", "agent.envs", is_package=True)


def _spec_modules() -> list[tuple[Path, str, bool]]:
    return [m for m in modules_of("simulation") if any(_matches(m[1], p) for p in SCENE_SPECS)]


def test_scene_specs_are_light() -> None:
    """What the manager may import stays light: the stdlib, pydantic, the kit and other specs (no engine)."""
    specs = _spec_modules()
    assert {"simulation.worker.scenes.spec", "simulation.worker.scenes.block_stacking_spec"} <= {m for _, m, _ in specs}
    bad = []
    for path, module, is_package in specs:
        for name in sorted(imported_modules(path.read_text(), module, is_package=is_package)):
            top = name.split(".")[0]
            if top in sys.stdlib_module_names or top in {"__future__", "pydantic", "services"}:
                continue
            if not any(_matches(name, p) for p in SCENE_SPECS):
                bad.append(f"{module} imports {name}")
    assert not bad, "a scene spec must stay light (the manager imports it):\n" + "\n".join(bad)
