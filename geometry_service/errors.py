"""Errors of the geometry service and library (a shallow hierarchy on the kit's domain errors)."""

from __future__ import annotations

from services.errors import InvalidInput


class GeometryInputError(InvalidInput):
    """Input that the geometry functions cannot work on (422)."""

    code = "invalid_geometry"


class InvalidMesh(GeometryInputError):
    """A mesh that is empty, non-finite, degenerate, not watertight, non-manifold or too large."""

    code = "invalid_mesh"


class UnsupportedFormat(GeometryInputError):
    """An export format the library does not write."""

    code = "unsupported_format"


class NotPrintable(GeometryInputError):
    """A tool path was asked for a candidate that is not printable (the reason is in ``extra``)."""

    code = "not_printable"
