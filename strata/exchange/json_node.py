"""Typed, range-checked access to parsed JSON, for readers of files nobody vouches for.

Reads nothing itself: a :class:`JsonNode` is one value of an already parsed document together with its JSON
path (``bufferViews[7].byteLength``) and the file it came from. Each accessor checks the value's JSON type,
range and finiteness before handing it out, and otherwise raises :class:`~strata.core.errors.InputError`
naming that path, so the error is one line that says which field is wrong and how. The rules:

* a number is a JSON number: not a string (``"512"``), not a boolean (``true``), not null;
* an integer is an integral JSON number written as one (``512``, not ``512.0``, nor ``5.12e2``);
* a number is finite (Python's ``json`` accepts ``NaN`` and ``Infinity``) and within the caller's range,
  checked on the exact value before any conversion (a 400-digit integer neither overflows nor wraps);
* a missing member is reported as missing, unless the caller gives a default.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

from strata.core.errors import InputError

MISSING = object()  # the value of an absent member


def describe(value: object) -> str:
    """A short phrase for a JSON value in an error message: ``a string ('12')``, ``NaN``, ``an object``."""
    if value is MISSING:
        return "nothing (the member is missing)"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value) if abs(value) < 10**30 else f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, float):
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "Infinity" if value > 0 else "-Infinity"
        return repr(value)
    if isinstance(value, str):
        return f"a string ({value[:40]!r})"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _range_text(lo: float | None, hi: float | None) -> str:
    def fmt(v: float) -> str:
        return f"{v:g}" if isinstance(v, float) else str(v)

    if lo is not None and hi is not None:
        return f" in {fmt(lo)}..{fmt(hi)}"
    if lo is not None:
        return f" ≥ {fmt(lo)}"
    if hi is not None:
        return f" ≤ {fmt(hi)}"
    return ""


class JsonNode:
    """``value`` (as parsed, or :data:`MISSING`) at JSON ``path`` in file ``source``."""

    __slots__ = ("path", "source", "value")

    def __init__(self, value: object, path: str, source: str | os.PathLike) -> None:
        self.value = value
        self.path = path
        self.source = source

    def error(self, message: str) -> InputError:
        """An :class:`InputError` naming this node's path (raise it)."""
        return InputError(self.source, self.path or "JSON", message)

    @property
    def present(self) -> bool:
        return self.value is not MISSING

    # ------------------------------------------------------------------------------------------- containers

    def object(self) -> dict:
        if not isinstance(self.value, dict):
            raise self.error(f"expected an object, got {describe(self.value)}")
        return self.value

    def has(self, key: str) -> bool:
        """Whether this object has member ``key`` (InputError if this is not an object)."""
        return key in self.object()

    def member(self, key: str) -> JsonNode:
        """The member ``key`` of this object (possibly missing: its accessors report that)."""
        return JsonNode(self.object().get(key, MISSING), f"{self.path}.{key}" if self.path else key, self.source)

    def items(self, length: int | None = None, min_length: int = 0) -> list[JsonNode]:
        """The elements of this list: exactly ``length`` of them when given, at least ``min_length``."""
        if not isinstance(self.value, list):
            raise self.error(f"expected a list, got {describe(self.value)}")
        n = len(self.value)
        if length is not None and n != length:
            raise self.error(f"expected a list of {length}, got {n} element(s)")
        if n < min_length:
            raise self.error(f"expected at least {min_length} element(s), got {n}")
        return [JsonNode(v, f"{self.path}[{i}]", self.source) for i, v in enumerate(self.value)]

    # ------------------------------------------------------------------------------------------- scalars

    def integer(self, lo: int | None = None, hi: int | None = None, default: int | object = MISSING,
                note: str = "") -> int:
        """An integer in lo..hi (``note`` explains the bound in the message)."""
        v = self.value
        if v is MISSING and default is not MISSING:
            return default
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(f"expected an integer, got {describe(v)}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            want = str(lo) if lo == hi else f"an integer{_range_text(lo, hi)}"
            raise self.error(f"expected {want}{note}, got {describe(v)}")
        return v

    def number(self, lo: float | None = None, hi: float | None = None, default: float | object = MISSING,
               note: str = "") -> float:
        """A finite number in [lo, hi], as a float."""
        v = self.value
        if v is MISSING and default is not MISSING:
            return default
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.error(f"expected a number, got {describe(v)}")
        if isinstance(v, float) and not math.isfinite(v):
            raise self.error(f"expected a finite number, got {describe(v)}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):  # exact for ints of any size
            raise self.error(f"expected a number{_range_text(lo, hi)}{note}, got {describe(v)}")
        try:
            return float(v)
        except OverflowError:  # an integer beyond the float range and no bound given
            raise self.error(f"expected a number in the float range, got {describe(v)}") from None

    def string(self, choices: Sequence[str] | None = None, default: str | object = MISSING) -> str:
        """A string, one of ``choices`` when given."""
        v = self.value
        if v is MISSING and default is not MISSING:
            return default
        if not isinstance(v, str):
            raise self.error(f"expected a string, got {describe(v)}")
        if choices is not None and v not in choices:
            want = repr(choices[0]) if len(choices) == 1 else f"one of {', '.join(repr(c) for c in choices)}"
            raise self.error(f"expected {want}, got {describe(v)}")
        return v

    def boolean(self, default: bool | object = MISSING) -> bool:
        v = self.value
        if v is MISSING and default is not MISSING:
            return default
        if not isinstance(v, bool):
            raise self.error(f"expected true or false, got {describe(v)}")
        return v

    def index(self, count: int, what: str) -> int:
        """An index into the file's list ``what`` of ``count`` entries."""
        if count == 0:
            v = self.integer()
            raise self.error(f"index {v} into {what}, but the file has no {what}")
        return self.integer(0, count - 1, note=f" (an index into {what})")
