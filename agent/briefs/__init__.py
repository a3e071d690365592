"""Briefs: goals a designer states and a program checks (issue 35).

* :mod:`agent.briefs.models` -- the JSON briefs (pydantic) and the concrete goals drawn from them;
* :mod:`agent.briefs.checks` -- the exact check of a goal on a state mesh and the goal vectors of the
  goal-conditioned env (:mod:`agent.envs.goal_printing`);
* :mod:`agent.briefs.geometry` -- vertical rays through the state mesh;
* :mod:`agent.briefs.target_mesh` -- a shape's target as a closed mesh file (``"mesh": "arch.stl"``), read here on
  the client and never by a service;
* ``library/*.json`` -- the shipped briefs (package data), ``train`` and ``held_out``.

:func:`load` reads a brief from a file, a JSON text or a library name; :func:`select` a set of library briefs by
name, family and split (``"train"``, ``"held_out:column"``, ``"column-on-block"``, ...). Every mistake is a
:class:`BriefError` of one line: what was expected and what came. A brief's ``mesh`` path is relative to the
brief file's folder (the library's for a library brief, the working directory for a JSON text), or absolute.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pydantic

from agent.briefs.models import BRIEF_ADAPTER, AnyBrief, Goal, draw
from agent.briefs.target_mesh import MeshError

LIBRARY_DIR = Path(__file__).resolve().parent / "library"
FAMILIES = ("column", "canopy", "bridge", "shape")
SPLITS = ("train", "held_out")

__all__ = ["FAMILIES", "LIBRARY_DIR", "SPLITS", "AnyBrief", "BriefError", "Goal", "draw", "library", "load",
           "parse", "select"]


class BriefError(ValueError):
    """A brief that is not one: one line, expected vs got."""


def parse(data: Any, where: str = "the brief", base_dir: str | Path | None = None) -> AnyBrief:
    """A brief from decoded JSON; a :class:`BriefError` naming the first bad field. ``base_dir``: the folder a
    ``mesh`` path is relative to (None: the working directory)."""
    try:
        return BRIEF_ADAPTER.validate_python(data, context={"base_dir": base_dir})
    except pydantic.ValidationError as exc:
        first = exc.errors()[0]
        error = (first.get("ctx") or {}).get("error")
        if isinstance(error, MeshError):  # its own line already says what was expected, what came, what to do
            raise BriefError(f"{where}: {error}") from None
        # pydantic's path names the union's tag and constrained types ("column.height.constrained-float"): the
        # brief's own field names are what the designer wrote
        path = [str(p) for p in first["loc"]]
        if path and path[0] in FAMILIES:
            path = path[1:]
        loc = ".".join(p for p in path if "-" not in p and "[" not in p) or "(top level)"
        got = first.get("input")
        text = json.dumps(got) if isinstance(got, (dict, list, str, int, float, bool)) or got is None else repr(got)
        if len(text) > 120:
            text = text[:117] + "..."
        raise BriefError(f"{where}: expected {loc} to be valid ({first['msg']}), got {text}") from None


def library() -> dict[str, AnyBrief]:
    """Every shipped brief by name."""
    out: dict[str, AnyBrief] = {}
    for path in sorted(LIBRARY_DIR.glob("*.json")):
        brief = parse(json.loads(path.read_text()), where=f"library brief {path.name}", base_dir=LIBRARY_DIR)
        out[brief.name] = brief
    return out


def load(source: str | Path) -> AnyBrief:
    """A brief from a JSON file, a JSON object's text or the name of a library brief."""
    text = str(source).strip()
    if text.startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise BriefError(f"expected the brief as a JSON object, got invalid JSON ({exc})") from None
        return parse(data)
    path = Path(text)
    if path.is_file():
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise BriefError(f"expected {path} to hold a JSON brief, got invalid JSON ({exc})") from None
        return parse(data, where=str(path), base_dir=path.resolve().parent)
    shipped = library()
    if text in shipped:
        return shipped[text]
    raise BriefError(f"expected a brief file, a JSON object or a library brief ({', '.join(sorted(shipped))}), "
                     f"got {text!r}")


def select(spec: str | list[str]) -> list[AnyBrief]:
    """Library briefs: each item a brief name, a split (``train``, ``held_out``), a family, or ``split:family``;
    a list or a comma-separated text of items, united in library order."""
    items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
    shipped = library()
    chosen: dict[str, AnyBrief] = {}
    for item in items:
        split, _, family = item.partition(":") if ":" in item else (
            (item, "", "") if item in SPLITS else ("", "", item))
        if item in shipped:
            chosen[item] = shipped[item]
            continue
        if (split and split not in SPLITS) or (family and family not in FAMILIES):
            raise BriefError(f"expected a library brief name, a split ({', '.join(SPLITS)}), a family "
                             f"({', '.join(FAMILIES)}) or split:family, got {item!r}")
        found = {n: b for n, b in shipped.items() if (not split or b.split == split) and
                 (not family or b.kind == family)}
        if not found:
            raise BriefError(f"expected library briefs for {item!r}, got none")
        chosen.update(found)
    if not chosen:
        raise BriefError(f"expected at least one brief, got {spec!r}")
    return [b for n, b in shipped.items() if n in chosen]
