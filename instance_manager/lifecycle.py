"""The instance lifecycle as an explicit state machine (after Supervisor's process states)."""

from __future__ import annotations

from enum import StrEnum


class State(StrEnum):
    STARTING = "STARTING"
    RUNNING = "RUNNING"
    BACKOFF = "BACKOFF"
    STOPPING = "STOPPING"
    EXITED = "EXITED"
    FATAL = "FATAL"


#: allowed transitions: from -> the states it may go to
TRANSITIONS: dict[State, frozenset[State]] = {
    State.STARTING: frozenset({State.RUNNING, State.BACKOFF, State.FATAL, State.STOPPING}),
    State.RUNNING: frozenset({State.STOPPING, State.BACKOFF, State.FATAL}),
    State.BACKOFF: frozenset({State.STARTING, State.FATAL, State.STOPPING}),
    State.STOPPING: frozenset({State.EXITED, State.STARTING}),
    State.EXITED: frozenset({State.STARTING}),
    State.FATAL: frozenset({State.STARTING, State.STOPPING}),
}

#: states with (or about to have) a worker process: they count against capacity
LIVE: frozenset[State] = frozenset({State.STARTING, State.RUNNING, State.BACKOFF, State.STOPPING})


class IllegalTransition(RuntimeError):
    """A transition the table does not allow: a bug in the manager, never the client's fault."""


def check_transition(current: State, target: State) -> None:
    if target not in TRANSITIONS[current]:
        raise IllegalTransition(f"expected a transition from {current} to one of "
                                f"{sorted(TRANSITIONS[current])}, got {target}")
