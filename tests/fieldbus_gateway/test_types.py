from __future__ import annotations

import pytest

from fieldbus_gateway.errors import TypeMismatch
from fieldbus_gateway.types import parse_type


@pytest.mark.parametrize(("text", "bits"), [("SINT", 8), ("INT", 16), ("DINT", 32), ("LINT", 64), ("usint", 8),
                                            ("UINT", 16), ("udint", 32), ("ULINT", 64), ("REAL", 32),
                                            ("LREAL", 64), ("BYTE", 8), ("BOOL", 8), ("TIME", 32)])
def test_iec_widths(text: str, bits: int) -> None:
    assert parse_type(text).size * 8 == bits


@pytest.mark.parametrize(("text", "value"), [("SINT", 127), ("SINT", -128), ("INT", -32768), ("UINT", 65535),
                                             ("DINT", 2**31 - 1), ("LINT", -(2**63)), ("ULINT", 2**64 - 1)])
def test_integer_bounds_accept(text: str, value: int) -> None:
    assert parse_type(text).coerce(value) == value


@pytest.mark.parametrize(("text", "value"), [("SINT", 128), ("INT", 32768), ("USINT", -1), ("DINT", 2**31),
                                             ("UDINT", -1), ("INT", 1.5), ("INT", True), ("BOOL", 1),
                                             ("REAL", "x"), ("REAL", 1e39), ("STRING(4)", "abcde"),
                                             ("DATE", "2024-13-01"), ("TIME", "soon"), ("ARRAY[0..1] OF INT", [1])])
def test_wrong_values_rejected(text: str, value: object) -> None:
    with pytest.raises(TypeMismatch):
        parse_type(text).coerce(value)


def test_strings_and_legacy_spellings() -> None:
    assert parse_type("string").length == 80
    assert parse_type("string20").name == "STRING(20)"
    assert parse_type("STRING[12]").name == "STRING(12)"
    assert parse_type("int[4]").name == "ARRAY[0..3] OF INT"
    assert parse_type("ARRAY [1..8] OF LREAL").count == 8
    assert parse_type("ARRAY[1..2] OF STRING(10)").element.name == "STRING(10)"
    with pytest.raises(TypeMismatch):
        parse_type("FLOAT")


@pytest.mark.parametrize(("text", "value"), [("INT", -1234), ("LREAL", 3.25), ("REAL", 1.5), ("BOOL", True),
                                             ("STRING(10)", "nozzle"), ("TIME", 1500), ("DATE", "2024-02-29"),
                                             ("ARRAY[0..2] OF DINT", [1, -2, 3]), ("ULINT", 2**64 - 1)])
@pytest.mark.parametrize("order", ["<", ">"])
def test_pack_round_trip(text: str, value: object, order: str) -> None:
    t = parse_type(text)
    raw = t.pack(t.coerce(value), order)
    assert len(raw) == t.byte_size
    assert t.unpack(raw, order) == value


def test_time_literals_and_lenient_text() -> None:
    t = parse_type("TIME")
    assert t.coerce("T#1s500ms") == 1500
    assert t.coerce("T#2m") == 120_000
    assert parse_type("BOOL").coerce("true", lenient=True) is True
    assert parse_type("INT").coerce("12", lenient=True) == 12
    with pytest.raises(TypeMismatch):
        parse_type("BOOL").coerce("true")
