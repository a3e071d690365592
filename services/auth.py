"""Bearer-token dependency for routes that move a machine, write a PLC variable or kill processes."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from services.errors import Unauthorized

_bearer = HTTPBearer(auto_error=False, description="DEEPBUILDER_TOKEN")


def check_token(expected: str | None, presented: str | None) -> None:
    """Raise :class:`Unauthorized` unless ``presented`` equals ``expected`` (constant time).

    An empty or blank ``expected`` is no token at all (docker-compose's ``${DEEPBUILDER_TOKEN:-}``): refused."""
    if expected is None or not expected.strip():
        raise Unauthorized("this route needs a token, but the service has none configured (set DEEPBUILDER_TOKEN)")
    if not presented:
        raise Unauthorized("expected 'Authorization: Bearer <DEEPBUILDER_TOKEN>', got no credentials")
    if not hmac.compare_digest(expected.encode(), presented.encode()):
        raise Unauthorized("expected the configured DEEPBUILDER_TOKEN, got a different token")


def require_token(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """FastAPI dependency: the app's settings (``app.state.settings``) hold the token."""
    secret = request.app.state.settings.token
    check_token(secret.get_secret_value() if secret else None, credentials.credentials if credentials else None)


TokenDep = Annotated[None, Depends(require_token)]

#: the bearer scheme of the OpenAPI spec, for routes that check the token themselves (with other credentials)
bearer_scheme = _bearer
