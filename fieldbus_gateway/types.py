"""IEC 61131-3 elementary types, strings and arrays: parsing, value checking and byte encoding.

The widths are IEC's (SINT 8, INT 16, DINT 32, LINT 64 bit), not the original TwinCAT-HTTP-Server's
(which read SINT as 16, INT as 32 and DINT as 64 bit). JSON forms: BOOL bool, integers int, REAL/LREAL
float, STRING str, TIME int milliseconds (IEC literals like ``T#1s500ms`` accepted on input),
DATE ``"YYYY-MM-DD"`` (stored on the PLC as seconds since 1970, as TwinCAT does), arrays lists.
"""

from __future__ import annotations

import datetime as dt
import math
import re
import struct
from dataclasses import dataclass
from typing import Any

from fieldbus_gateway.errors import TypeMismatch

#: name -> (kind, bytes, struct format, lowest, highest)
_BASE: dict[str, tuple[str, int, str, float | None, float | None]] = {
    "BOOL": ("bool", 1, "?", None, None),
    "BYTE": ("int", 1, "B", 0, 2**8 - 1),
    "WORD": ("int", 2, "H", 0, 2**16 - 1),
    "DWORD": ("int", 4, "I", 0, 2**32 - 1),
    "SINT": ("int", 1, "b", -(2**7), 2**7 - 1),
    "USINT": ("int", 1, "B", 0, 2**8 - 1),
    "INT": ("int", 2, "h", -(2**15), 2**15 - 1),
    "UINT": ("int", 2, "H", 0, 2**16 - 1),
    "DINT": ("int", 4, "i", -(2**31), 2**31 - 1),
    "UDINT": ("int", 4, "I", 0, 2**32 - 1),
    "LINT": ("int", 8, "q", -(2**63), 2**63 - 1),
    "ULINT": ("int", 8, "Q", 0, 2**64 - 1),
    "REAL": ("float", 4, "f", -3.4028234663852886e38, 3.4028234663852886e38),
    "LREAL": ("float", 8, "d", None, None),
    "TIME": ("time", 4, "I", 0, 2**32 - 1),
    "DATE": ("date", 4, "I", None, None),
}
DEFAULT_STRING_LENGTH = 80
_EPOCH = dt.date(1970, 1, 1)
_ARRAY_RE = re.compile(r"^ARRAY\s*\[\s*(-?\d+)\s*\.\.\s*(-?\d+)\s*\]\s*OF\s+(.+)$", re.IGNORECASE)
_LEGACY_ARRAY_RE = re.compile(r"^(.+?)\s*\[\s*(\d+)\s*\]$")
_STRING_RE = re.compile(r"^(?:W?STRING)\s*(?:[(\[]\s*(\d+)\s*[)\]]|(\d+))?$", re.IGNORECASE)
_TIME_RE = re.compile(r"^(?:T|TIME)#(?:(\d+(?:\.\d+)?)d)?_?(?:(\d+(?:\.\d+)?)h)?_?(?:(\d+(?:\.\d+)?)m(?!s))?_?"
                      r"(?:(\d+(?:\.\d+)?)s)?_?(?:(\d+(?:\.\d+)?)ms)?$", re.IGNORECASE)


@dataclass(frozen=True)
class IecType:
    """One IEC 61131-3 type. ``count`` is set for arrays (``ARRAY[lower..lower+count-1] OF base``)."""

    base: str
    kind: str
    size: int
    fmt: str
    lo: float | None = None
    hi: float | None = None
    length: int | None = None  # STRING(N)
    count: int | None = None
    lower: int = 0

    @property
    def name(self) -> str:
        elem = f"STRING({self.length})" if self.kind == "string" else self.base
        if self.count is None:
            return elem
        return f"ARRAY[{self.lower}..{self.lower + self.count - 1}] OF {elem}"

    @property
    def element(self) -> IecType:
        return IecType(self.base, self.kind, self.size, self.fmt, self.lo, self.hi, self.length)

    @property
    def byte_size(self) -> int:
        return self.size * (self.count or 1)

    def same_as(self, other: IecType) -> bool:
        """Same base, width and shape; strings of any declared length match."""
        return (self.base, self.count) == (other.base, other.count)

    # --- values -------------------------------------------------------------------------------------
    def coerce(self, value: Any, *, lenient: bool = False) -> Any:
        """Check a JSON value against this type and return its canonical Python form.

        ``lenient`` also accepts text such as ``"true"`` or ``"12.5"`` (the legacy route's clients)."""
        if self.count is not None:
            if not isinstance(value, list | tuple):
                raise TypeMismatch(f"expected a list of {self.count} {self.element.name}, got {_show(value)}")
            if len(value) != self.count:
                raise TypeMismatch(f"expected {self.count} elements of {self.element.name}, got {len(value)}")
            elem = self.element
            return [elem.coerce(v, lenient=lenient) for v in value]
        if lenient and isinstance(value, str) and self.kind not in ("string", "date", "time"):
            value = _parse_text(value, self.kind)
        return _COERCE[self.kind](self, value)

    def pack(self, value: Any, byteorder: str = "<") -> bytes:
        """Bytes of a canonical value (``<`` little endian as ADS, ``>`` big endian)."""
        if self.count is not None:
            elem = self.element
            return b"".join(elem.pack(v, byteorder) for v in value)
        if self.kind == "string":
            raw = str(value).encode("latin-1", errors="replace")
            return raw.ljust(self.size, b"\x00")
        return struct.pack(byteorder + self.fmt, self.to_plc(value))

    def unpack(self, raw: bytes, byteorder: str = "<") -> Any:
        if self.count is not None:
            elem = self.element
            return [elem.unpack(raw[i * elem.size:(i + 1) * elem.size], byteorder) for i in range(self.count)]
        if self.kind == "string":
            return raw.split(b"\x00", 1)[0].decode("latin-1")
        return self.from_plc(struct.unpack(byteorder + self.fmt, raw[: self.size])[0])

    def to_plc(self, value: Any) -> Any:
        """Canonical value -> the number a PLC stores (DATE as seconds since 1970)."""
        if self.count is not None:
            return [self.element.to_plc(v) for v in value]
        if self.kind == "date":
            return (dt.date.fromisoformat(value) - _EPOCH).days * 86400
        return value

    def from_plc(self, value: Any) -> Any:
        """What a PLC/protocol library returned -> canonical value."""
        if self.count is not None:
            return [self.element.from_plc(v) for v in value]
        if self.kind == "date":
            return (_EPOCH + dt.timedelta(seconds=int(value))).isoformat()
        if self.kind == "bool":
            return bool(value)
        if self.kind == "float":
            return float(value)
        if self.kind in ("int", "time"):
            return int(value)
        if isinstance(value, bytes):
            return value.split(b"\x00", 1)[0].decode("latin-1")
        return str(value)


def _show(value: Any) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) < 60 else text[:57] + '...'}"


def _parse_text(text: str, kind: str) -> Any:
    t = text.strip()
    if kind == "bool":
        low = t.lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        return text
    try:
        return int(t) if kind == "int" else float(t)
    except ValueError:
        return text


def _coerce_bool(_: IecType, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    raise TypeMismatch(f"expected BOOL (true or false), got {_show(value)}")


def _coerce_int(t: IecType, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeMismatch(f"expected an integer for {t.base}, got {_show(value)}")
    if isinstance(value, float):
        if not value.is_integer():
            raise TypeMismatch(f"expected an integer for {t.base}, got {value!r}")
        value = int(value)
    if t.lo is not None and t.hi is not None and not t.lo <= value <= t.hi:
        raise TypeMismatch(f"expected {t.base} in [{int(t.lo)}, {int(t.hi)}] ({t.size * 8} bit), got {value}")
    return int(value)


def _coerce_float(t: IecType, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeMismatch(f"expected a number for {t.base}, got {_show(value)}")
    out = float(value)
    if not math.isfinite(out) or (t.hi is not None and abs(out) > t.hi):
        raise TypeMismatch(f"expected a finite {t.base} ({t.size * 8} bit), got {value!r}")
    return out


def _coerce_string(t: IecType, value: Any) -> str:
    if not isinstance(value, str):
        raise TypeMismatch(f"expected a string for {t.name}, got {_show(value)}")
    limit = t.length or DEFAULT_STRING_LENGTH
    if len(value.encode("latin-1", errors="replace")) > limit:
        raise TypeMismatch(f"expected at most {limit} characters for {t.name}, got {len(value)}")
    return value


def _coerce_time(t: IecType, value: Any) -> int:
    if isinstance(value, str):
        m = _TIME_RE.match(value.strip())
        if not m or not any(m.groups()):
            raise TypeMismatch(f"expected TIME as milliseconds or a literal like T#1s500ms, got {value!r}")
        d, h, mi, s, ms = (float(g) if g else 0.0 for g in m.groups())
        value = round(((d * 24 + h) * 60 + mi) * 60_000 + s * 1000 + ms)
    return _coerce_int(t, value)


def _coerce_date(_: IecType, value: Any) -> str:
    if isinstance(value, str):
        text = value.strip()
        for prefix in ("DATE#", "D#"):
            if text.upper().startswith(prefix):
                text = text[len(prefix):]
        try:
            day = dt.date.fromisoformat(text)
        except ValueError:
            day = None
        if day is not None and day >= _EPOCH:
            return day.isoformat()
    raise TypeMismatch(f"expected DATE as 'YYYY-MM-DD' (1970 or later), got {_show(value)}")


_COERCE = {"bool": _coerce_bool, "int": _coerce_int, "float": _coerce_float, "string": _coerce_string,
           "time": _coerce_time, "date": _coerce_date}


def parse_type(text: str) -> IecType:
    """``INT``, ``STRING(20)``, ``ARRAY[0..3] OF LREAL`` and the legacy spellings ``int``, ``string20``,
    ``string``, ``lreal[4]`` (case-insensitive)."""
    raw = text.strip()
    m = _ARRAY_RE.match(raw)
    if m:
        lower, upper = int(m.group(1)), int(m.group(2))
        if upper < lower:
            raise TypeMismatch(f"expected an array range low..high with high >= low, got {raw!r}")
        elem = parse_type(m.group(3))
        if elem.count is not None:
            raise TypeMismatch(f"expected a one-dimensional array, got {raw!r}")
        return _array(elem, upper - lower + 1, lower)
    m = _LEGACY_ARRAY_RE.match(raw)
    if m and not _STRING_RE.match(raw):
        elem = parse_type(m.group(1))
        count = int(m.group(2))
        if count < 1 or elem.count is not None:
            raise TypeMismatch(f"expected type[N] with N >= 1, got {raw!r}")
        return _array(elem, count, 0)
    m = _STRING_RE.match(raw)
    if m:
        length = int(m.group(1) or m.group(2) or DEFAULT_STRING_LENGTH)
        if not 1 <= length <= 255:
            raise TypeMismatch(f"expected STRING(N) with 1 <= N <= 255, got {raw!r}")
        return IecType("STRING", "string", length + 1, "s", length=length)
    key = raw.upper()
    if key not in _BASE:
        raise TypeMismatch(f"expected an IEC 61131-3 type ({', '.join(_BASE)}, STRING(N), ARRAY[a..b] OF T), "
                           f"got {raw!r}")
    kind, size, fmt, lo, hi = _BASE[key]
    return IecType(key, kind, size, fmt, lo, hi)


def _array(elem: IecType, count: int, lower: int) -> IecType:
    return IecType(elem.base, elem.kind, elem.size, elem.fmt, elem.lo, elem.hi, elem.length, count, lower)
