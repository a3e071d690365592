"""What a planner gives back (:class:`PlanResult`): shared by :mod:`agent.planner` and :mod:`agent.shape_planner`,
so that neither imports the other."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["PlanResult"]


@dataclass
class PlanResult:
    actions: list[list[float]] = field(default_factory=list)
    success: bool = False
    distance: float = 1.0
    simulated: int = 0
    segments: int = 0
    attempts: int = 1
    info: dict[str, Any] = field(default_factory=dict)
    #: the committed acts repeated on the helpers to keep them in the env's state (N - 1 a commit; not in
    #: ``simulated``, which is the plan's and the same for any number of instances)
    mirrored: int = 0
    #: every CEM round of every attempt: its candidates ``(population, 7)`` and their scores, in order
    rounds: list[tuple[np.ndarray, list[float]]] = field(default_factory=list)

    def row(self, seed: int) -> dict[str, Any]:
        play = self.info.get("play", {})
        return {"policy": "planner", "seed": seed, "brief": play.get("brief", ""), "kind": play.get("brief_kind", ""),
                "success": self.success, "distance": self.distance, "actions": len(self.actions),
                "segments": self.segments, "simulated": self.simulated, "attempts": self.attempts,
                "mirrored": self.mirrored}
