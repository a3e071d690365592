"""Fixtures of the agent tests: a real instance manager (``instance_manager.main:create_app`` under uvicorn
on a free loopback port, in a thread of the test process, with its own data dir) and env kwargs per id."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pydantic import SecretStr

import agent.envs  # noqa: F401  (registers the ids)
from agent.envs import ENVS
from tests.support.server import running_server

TOKEN = "agent-test-token"


@pytest.fixture(scope="session")
def manager_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    from instance_manager.config import Settings
    from instance_manager.main import create_app

    data_dir: Path = tmp_path_factory.mktemp("manager")
    settings = Settings(
        data_dir=data_dir,
        token=SecretStr(TOKEN),
        max_instances=6,
        heartbeat_interval_s=0.1,
        watchdog_interval_s=0.05,
        backoff_initial_s=0.05,
        min_uptime_s=0.2,
        log_level="WARNING",
    )
    with running_server(create_app(settings)) as url:
        yield url


@pytest.fixture
def env_kwargs(request: pytest.FixtureRequest) -> Any:
    """``env_kwargs(env_id, session)``: kwargs for ``gym.make``; HTTP ids get the test manager."""

    def make(env_id: str, session: str) -> dict[str, Any]:
        spec = {e.id: e for e in ENVS}[env_id]
        if spec.needs_manager:
            url = request.getfixturevalue("manager_url")
            return {"manager_url": url, "token": TOKEN, "session": session}
        return {"session": session}

    return make
