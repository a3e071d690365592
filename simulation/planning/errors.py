"""Errors of the planning package (based on the kit's :class:`~services.errors.DeepbuilderError`)."""

from __future__ import annotations

from services.errors import InvalidInput, Unavailable


class UnknownPlanner(InvalidInput):
    code = "unknown_planner"


class PlannerUnavailable(Unavailable):
    """The planner exists but its compiled part is not built here."""

    code = "planner_unavailable"
