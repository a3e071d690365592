from __future__ import annotations

import pytest

from services.config import ServiceSettings


def test_defaults_listen_on_loopback(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DEEPBUILDER_HOST", raising=False)
    s = ServiceSettings()
    assert s.host == "127.0.0.1"


def test_env_prefix(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DEEPBUILDER_TOKEN", "abc")
    monkeypatch.setenv("DEEPBUILDER_HOST", "0.0.0.0")
    s = ServiceSettings()
    assert s.token is not None and s.token.get_secret_value() == "abc"
    assert s.host == "0.0.0.0"
    assert "abc" not in repr(s)
