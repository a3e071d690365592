"""Settings shared by every service (pydantic-settings, prefix ``DEEPBUILDER_``).

Each service subclasses :class:`ServiceSettings` in its own ``config.py`` and names
its port variable, e.g. ``DEEPBUILDER_GEOMETRY_PORT``. The token and the host are
shared: ``DEEPBUILDER_TOKEN``, ``DEEPBUILDER_HOST``.
"""

from __future__ import annotations

from typing import Any

from pydantic import SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class ServiceSettings(BaseSettings):
    """Common settings. Listens on loopback unless told otherwise."""

    model_config = SettingsConfigDict(env_prefix="DEEPBUILDER_", extra="ignore", populate_by_name=True)

    host: str = "127.0.0.1"
    port: int = 8000
    #: Bearer token for routes that move a machine, write a PLC variable or kill processes.
    #: ``None`` means such routes are refused (401) -- there is no open default. An empty (or blank) value,
    #: as docker-compose's ``${DEEPBUILDER_TOKEN:-}`` gives, means the same: no token, never a valid empty one.
    token: SecretStr | None = None
    log_level: str = "INFO"
    #: Largest accepted request body in bytes (413 beyond).
    max_body_bytes: int = 8 * 1024 * 1024

    @field_validator("token", mode="before")
    @classmethod
    def _blank_token_is_none(cls, value: Any) -> Any:
        text = value.get_secret_value() if isinstance(value, SecretStr) else value
        if isinstance(text, str) and not text.strip():
            return None
        return value
