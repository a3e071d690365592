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


@pytest.mark.parametrize("value", ["", "   "])
def test_empty_token_means_no_token(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    """docker-compose's ``${DEEPBUILDER_TOKEN:-}`` sets an empty variable: that is no token, never a valid one."""
    monkeypatch.setenv("DEEPBUILDER_TOKEN", value)
    assert ServiceSettings().token is None
    assert ServiceSettings(token=value).token is None  # type: ignore[arg-type]
