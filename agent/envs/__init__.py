"""Every env id of deepbuilder, in ONE list, registered with Gymnasium on import of ``agent.envs``.

* ``deepbuilder/BlockStacking-v0``: the ``block_stacking`` scene through the instance manager over HTTP
  (kwargs ``manager_url`` = ``http://127.0.0.1:8000``, ``session``, ``token``, ``config`` = the scene's config).
* ``deepbuilder/BlockStackingLocal-v0``: the same scene code in this process, without HTTP.
* ``deepbuilder/Printing-v0`` / ``deepbuilder/PrintingLocal-v0``: the ``printing`` scene (case study B), the same
  two ways (:mod:`agent.envs.printing`).
* ``deepbuilder/PrintingGoal-v0`` / ``deepbuilder/PrintingGoalLocal-v0``: case B built to a brief, in Gymnasium's
  goal convention (``Dict`` observation, ``compute_reward``; :mod:`agent.envs.goal_printing`), the same two ways.
* ``deepbuilder/BlockStackingGoal-v0`` / ``deepbuilder/BlockStackingGoalLocal-v0``: case A built to a goal (a stack
  of N blocks whose top stands at a point), in the same convention (:mod:`agent.envs.goal_stacking`), the same two
  ways.

Tests run ``check_env`` and a seeded replay over :data:`ENV_IDS`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym


@dataclass(frozen=True)
class EnvSpec:
    id: str
    entry_point: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    #: "http" ids need a running instance manager
    needs_manager: bool = False


ENVS: tuple[EnvSpec, ...] = (
    EnvSpec(
        "deepbuilder/BlockStacking-v0",
        "agent.envs.block_stacking:BlockStackingEnv",
        {"backend": "http", "manager_url": "http://127.0.0.1:8000"},
        needs_manager=True,
    ),
    EnvSpec("deepbuilder/BlockStackingLocal-v0", "agent.envs.block_stacking:BlockStackingEnv", {"backend": "local"}),
    EnvSpec(
        "deepbuilder/Printing-v0",
        "agent.envs.printing:PrintingEnv",
        {"backend": "http", "manager_url": "http://127.0.0.1:8000"},
        needs_manager=True,
    ),
    EnvSpec("deepbuilder/PrintingLocal-v0", "agent.envs.printing:PrintingEnv", {"backend": "local"}),
    EnvSpec(
        "deepbuilder/PrintingGoal-v0",
        "agent.envs.goal_printing:PrintingGoalEnv",
        {"backend": "http", "manager_url": "http://127.0.0.1:8000"},
        needs_manager=True,
    ),
    EnvSpec("deepbuilder/PrintingGoalLocal-v0", "agent.envs.goal_printing:PrintingGoalEnv", {"backend": "local"}),
    EnvSpec(
        "deepbuilder/BlockStackingGoal-v0",
        "agent.envs.goal_stacking:BlockStackingGoalEnv",
        {"backend": "http", "manager_url": "http://127.0.0.1:8000"},
        needs_manager=True,
    ),
    EnvSpec("deepbuilder/BlockStackingGoalLocal-v0", "agent.envs.goal_stacking:BlockStackingGoalEnv",
            {"backend": "local"}),
)
ENV_IDS: tuple[str, ...] = tuple(e.id for e in ENVS)


def register_all() -> None:
    """Register every id (idempotent). The envs truncate themselves (20 drops, 30 prints): no TimeLimit wrapper."""
    for spec in ENVS:
        if spec.id not in gym.registry:
            gym.register(id=spec.id, entry_point=spec.entry_point, kwargs=dict(spec.kwargs))


register_all()
