"""Errors of the agent (client side), on the kit's shallow hierarchy."""

from __future__ import annotations

from services.errors import Conflict, InvalidInput, Unavailable


class InvalidAction(InvalidInput, ValueError):
    """An action or call the scene refused (wrong length, NaN/inf, bad args): 422 through HTTP."""


class InstanceRestarted(Conflict):
    """The instance behind the episode was restarted (409 from the manager): the episode's world is gone."""

    code = "instance_restarted"

    def __init__(self, detail: str, *, generation: int | None = None) -> None:
        super().__init__(detail, extra={"generation": generation})
        self.generation = generation


class WorkerFault(Unavailable):
    """The worker or the manager failed to answer (5xx, timeout, connection error): retry after a reset."""

    code = "worker_fault"


class NoCapacity(WorkerFault):
    """The manager has no free instance slot (503): its message names the sessions that hold the slots."""

    code = "no_capacity"


class BadEpisodes(InvalidInput, ValueError):
    """A file of a goal env's episodes (``agent.demos``) that is not one, or does not fit the learner's env."""

    code = "bad_episodes"


class UnknownPlan(InvalidInput, ValueError):
    """A ``--plan`` name that no named plan of the case has (:mod:`agent.plans`)."""

    code = "unknown_plan"
