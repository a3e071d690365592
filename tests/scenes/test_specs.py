"""Each built-in scene class and its light spec (``*_spec``) declare the same commands and models, so the manager,
which reads only the specs, validates exactly what the worker runs."""

from __future__ import annotations

import pytest
from pydantic import BaseModel

from simulation.worker.scenes import BUILTIN_SCENES, load_scene_class
from simulation.worker.scenes.base import NoArgs, Scene, command
from simulation.worker.scenes.spec import BUILTIN_SPECS, PING, CommandSpec, SceneConfig, SceneSpec, load_spec


def test_every_builtin_scene_has_a_spec() -> None:
    assert sorted(BUILTIN_SPECS) == sorted(BUILTIN_SCENES)


@pytest.mark.parametrize("name", sorted(BUILTIN_SCENES))
def test_scene_class_and_spec_agree(name: str) -> None:
    cls, spec = load_scene_class(BUILTIN_SCENES[name]), load_spec(BUILTIN_SPECS[name])
    assert cls.spec is spec
    assert spec.name == cls.name == name
    assert spec.scene == BUILTIN_SCENES[name]
    assert cls.Config is spec.config
    assert {c: (model, doc) for c, (_, model, doc) in cls.commands.items()} == {
        c: (s.args, s.doc) for c, s in spec.commands.items()}
    assert all(doc for _, _, doc in cls.commands.values()), "every command is documented in the spec"
    assert cls.describe() == spec.describe()
    assert spec.commands["ping"] == PING


class _Args(BaseModel):
    n: int = 0


_SPEC = SceneSpec(name="two", description="d", config=SceneConfig,
                  commands={"one": CommandSpec(NoArgs, "first"), "two": CommandSpec(_Args, "second")}, scene="x:Y")


def test_a_scene_that_differs_from_its_spec_is_refused() -> None:
    with pytest.raises(TypeError, match=r"commands of .* to be those of its spec"):
        class _Missing(Scene):  # lacks "two"
            spec = _SPEC

            @command(NoArgs)
            def one(self, args: NoArgs) -> None: ...

    with pytest.raises(TypeError, match=r"commands of .* to be those of its spec"):
        class _OtherModel(Scene):  # "two" takes other args than the spec says
            spec = _SPEC

            @command(NoArgs)
            def one(self, args: NoArgs) -> None: ...

            @command(NoArgs)
            def two(self, args: NoArgs) -> None: ...


def test_a_scene_matching_its_spec_takes_its_name_config_and_docs() -> None:
    class _Two(Scene):
        spec = _SPEC

        @command(NoArgs)
        def one(self, args: NoArgs) -> None: ...

        @command(_Args)
        def two(self, args: _Args) -> None: ...

    assert (_Two.name, _Two.description, _Two.Config) == ("two", "d", SceneConfig)
    assert {c: doc for c, (_, _, doc) in _Two.commands.items()} == {"ping": PING.doc, "one": "first", "two": "second"}


def test_a_scene_without_a_spec_gets_one_derived() -> None:
    spec = load_spec("tests.instance_manager.scenes:CrashyScene")
    cls = load_scene_class("tests.instance_manager.scenes:CrashyScene")
    assert spec is cls.spec
    assert spec.scene == "tests.instance_manager.scenes:CrashyScene"
    assert spec.describe() == cls.describe()
    assert {c: s.args for c, s in spec.commands.items()} == {c: m for c, (_, m, _) in cls.commands.items()}
    assert spec.commands["echo"].doc.startswith("Return the value")


def test_load_spec_refuses_what_is_no_spec() -> None:
    with pytest.raises(TypeError, match="SceneSpec or a Scene class"):
        load_spec("simulation.worker.scenes.spec:PING")
