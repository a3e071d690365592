"""The lifecycle table: every state reachable, guarded transitions refused."""

from __future__ import annotations

import pytest

from instance_manager.lifecycle import LIVE, TRANSITIONS, IllegalTransition, State, check_transition


def test_every_state_is_reachable_from_exited() -> None:
    seen, todo = {State.EXITED}, [State.EXITED]
    while todo:
        for nxt in TRANSITIONS[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    assert seen == set(State)


@pytest.mark.parametrize(("a", "b"), [(State.EXITED, State.RUNNING), (State.FATAL, State.RUNNING),
                                      (State.RUNNING, State.STARTING), (State.EXITED, State.BACKOFF),
                                      (State.STOPPING, State.RUNNING)])
def test_illegal_transitions_are_refused(a: State, b: State) -> None:
    with pytest.raises(IllegalTransition, match=f"from {a}"):
        check_transition(a, b)


def test_allowed_transitions_pass_and_dead_states_do_not_count_as_live() -> None:
    check_transition(State.STARTING, State.RUNNING)
    check_transition(State.BACKOFF, State.FATAL)
    assert State.FATAL not in LIVE and State.EXITED not in LIVE
