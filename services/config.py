"""Settings shared by every service (pydantic-settings, prefix ``DEEPBUILDER_``).

Each service subclasses :class:`ServiceSettings` in its own ``config.py`` and names
its port variable, e.g. ``DEEPBUILDER_GEOMETRY_PORT``. The token and the host are
shared: ``DEEPBUILDER_TOKEN``, ``DEEPBUILDER_HOST``.
"""

from __future__ import annotations

from pydantic import SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict


class ServiceSettings(BaseSettings):
    """Common settings. Listens on loopback unless told otherwise."""

    model_config = SettingsConfigDict(env_prefix="DEEPBUILDER_", extra="ignore", populate_by_name=True)

    host: str = "127.0.0.1"
    port: int = 8000
    #: Bearer token for routes that move a machine, write a PLC variable or kill processes.
    #: ``None`` means such routes are refused (401) -- there is no open default.
    token: SecretStr | None = None
    log_level: str = "INFO"
    #: Largest accepted request body in bytes (413 beyond).
    max_body_bytes: int = 8 * 1024 * 1024
