"""Domain errors of the fieldbus gateway (mapped to HTTP by the kit's one handler)."""

from __future__ import annotations

from services.errors import Conflict, DeepbuilderError, Forbidden, InvalidInput, NotFound, Unavailable, UpstreamError


class UnknownVariable(NotFound):
    code = "unknown_variable"


class ReadOnly(Forbidden):
    code = "read_only"


class TypeMismatch(InvalidInput):
    code = "type_mismatch"


class OutOfLimits(InvalidInput):
    code = "out_of_limits"


class PlcUnavailable(Unavailable):
    """The PLC behind a driver cannot be reached now; the driver reconnects by itself."""

    code = "plc_unavailable"


class PlcError(UpstreamError):
    """The PLC answered, but with an error (e.g. ADS 1808: symbol not found)."""

    code = "plc_error"


class InterlockRefused(Conflict):
    code = "interlock"


class ConfigError(DeepbuilderError):
    code = "config_error"


class ConnectionLost(Exception):
    """Raised inside drivers when the transport fails; the driver turns it into :class:`PlcUnavailable`."""
