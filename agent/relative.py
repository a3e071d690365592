"""Which observation values a relative critic subtracts the action from (``--critic-relative``): names per case.

``[[obs_index, action_index], ...]``; :mod:`agent.critic_features` gives the critic ``action[a] - obs[o]`` for each
pair and one norm per group, a group being a run of consecutive pairs with distinct action indices (x, y of one
object). No jax here: the CLI checks a spec before any learner is built.

* ``tip`` (case A, ``--observe heights+tip``): the drop's x, y against the tallest stack's top (the values after
  the 12 x 12 heights, normalised over the field as the pose action's x, y).
* ``objects`` (case B, ``--observe encoded+objects[+last]``, the pose action over the field): the print's x, y
  against the top of the structure on each block slot, and against the tallest structure's top (the objects'
  x, y are in field units, as the pose action's).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from agent import cases
from agent.envs import block_stacking, printing, scene_api

NAMES = ("tip", "objects")


def groups(pairs: list[list[int]]) -> list[list[int]]:
    """The pairs' indices split into groups (runs of pairs with distinct action indices): ``[[0, 1], [2, 3]]``."""
    out: list[list[int]] = []
    for i, (_, a) in enumerate(pairs):
        if not out or a in {pairs[j][1] for j in out[-1]}:
            out.append([])
        out[-1].append(i)
    return out


def critic_pairs(spec: str, env_id: str, env_kwargs: Mapping[str, Any], flag: str = "--critic-relative"
                 ) -> list[list[int]]:
    """The pairs of ``spec``: one of :data:`NAMES` for the env, or ``OBS:ACT[,OBS:ACT...]``; ``ValueError`` naming
    what was expected (and ``flag``, the option that gave it: ``--critic-relative`` or ``--actor-relative``)."""
    if spec == "tip":
        return _tip(env_id, env_kwargs, flag)
    if spec == "objects":
        return _objects(env_id, env_kwargs, flag)
    pairs = []
    for item in spec.split(","):
        o, sep, a = item.partition(":")
        if not (sep and o.strip().isdigit() and a.strip().isdigit()):
            raise ValueError(f"expected {flag} to be one of {', '.join(NAMES)} or OBS:ACT pairs of "
                             f"indices (e.g. 144:0,145:1), got {spec!r}")
        pairs.append([int(o), int(a)])
    return pairs


def _tip(env_id: str, env_kwargs: Mapping[str, Any], flag: str) -> list[list[int]]:
    observe = env_kwargs.get("observe")
    if cases.case_of(env_id) is not cases.CASE_A or observe != "heights+tip":
        raise ValueError(f"expected case a with --observe heights+tip for {flag} tip (its values locate "
                         f"the tip), got {env_id} with --observe {observe or 'the default'}")
    n = scene_api.GRID[0] * scene_api.GRID[1]
    assert block_stacking.TIP_VALUES >= 2  # x, y first (BlockStackingEnv._observe)
    return [[n, 0], [n + 1, 1]]


def _objects(env_id: str, env_kwargs: Mapping[str, Any], flag: str) -> list[list[int]]:
    observe = str(env_kwargs.get("observe") or "")
    cfg = dict(env_kwargs.get("config") or {})
    aim = env_kwargs.get("aim", "field")
    if cases.case_of(env_id) is not cases.CASE_B or not observe.startswith("encoded+objects") or aim != "field" \
            or cfg.get("action_mode") != "pose":
        raise ValueError(f"expected case b with --observe encoded+objects and the pose action over the field (--action "
                         f"pose or structure, no --aim block) for {flag} objects, got {env_id} with "
                         f"--observe {observe or 'the default'}, aim {aim}, action mode "
                         f"{cfg.get('action_mode', 'joints')}")
    cfg.setdefault("encoder", "cp4")
    scene = printing.PrintingConfig(**cfg)
    slots = max(scene.initial_blocks[1], len(scene.block_positions or ()))
    base = printing.observation_size(str(cfg["encoder"]), tuple(cfg.get("sdf_shape", (64, 64, 64))))
    pairs = []
    for k in range(slots):  # the top x, y of the structure on block k: values 3, 4 of its slot
        top = base + k * printing.BLOCK_VALUES + 3
        pairs += [[top, 0], [top + 1, 1]]
    tallest = base + slots * printing.BLOCK_VALUES
    return [*pairs, [tallest, 0], [tallest + 1, 1]]
