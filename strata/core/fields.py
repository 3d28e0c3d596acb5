"""Typed fields of parsed input: the one place that decides what a number, a whole number, a vector, a matrix,
a string, a list or an object is, for every reader (JSON files, option values).

JSON and Python are both lenient where a field is not: ``true`` is an ``int``, ``"1.5"`` converts with
``float``, ``1e999`` parses as infinity, and numpy turns a list of strings into numbers. Each function here
takes the parsed value and the place it came from, and returns it typed or raises
:class:`~strata.core.errors.InputError` ``(source, field, message)`` naming the field: a bool or a string is
never a number, a number is finite, a whole number has no fraction (and, where the format says so, is written
without one: ``integer(..., whole_floats=False)`` refuses ``512.0``), an array has exactly the shape asked for,
bounds are checked on the exact value (a 400-digit integer neither overflows nor wraps). A bad value is shown
by :func:`shown`. Pass :data:`MISSING` (``d.get(key, MISSING)``) for an absent key to get "missing" as the
message. :class:`strata.core.json_node.JsonNode` applies these rules along a document's JSON paths.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from strata.core.errors import InputError

MISSING = object()  # stands for an absent key: ``fields.number(d.get("x", MISSING), ...)`` says "missing"
Source = str | os.PathLike


def shown(value: object, limit: int = 40) -> str:
    """A bad value as an error message shows it: spelled as in a JSON file (``true``, ``null``, ``NaN``,
    ``[1, 2]``; strings quoted ``'12'``), cut short (``a list of 40``, ``an integer of 400 digits``)."""
    text = _spelled(value, limit)
    if text is not None:
        return text
    if isinstance(value, list | dict):
        return f"a list of {len(value)}" if isinstance(value, list) else f"an object of {len(value)} keys"
    if isinstance(value, int):  # beyond ``limit`` digits (and perhaps beyond what str() converts)
        return f"an integer of {len(str(abs(value))) if value.bit_length() < 14_000 else 'over 4000'} digits"
    text = repr(value[:limit] if isinstance(value, str) else value)
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _spelled(value: object, budget: int) -> str | None:
    """``value`` spelled in full (see :func:`shown`), or None if that takes more than ``budget`` characters.
    Each level of nesting costs two, so the recursion stops within ``budget / 2`` levels."""
    if value is MISSING:
        return "nothing"
    if isinstance(value, np.generic):  # a numpy scalar shows as the number it holds
        value = value.item()
    if value is None or isinstance(value, bool):
        return {None: "null", True: "true", False: "false"}[value]
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if math.isnan(value) else "Infinity" if value > 0 else "-Infinity"
    if isinstance(value, list | dict):
        parts, used = [], 2
        for item in value.items() if isinstance(value, dict) else value:
            key = f"{item[0]!r}: " if isinstance(value, dict) else ""
            part = _spelled(item[1] if isinstance(value, dict) else item, budget - used - len(key))
            if part is None:
                return None
            parts.append(key + part)
            used += len(key) + len(part) + 2
        text = ", ".join(parts).join("{}" if isinstance(value, dict) else "[]")
    elif isinstance(value, int) and value.bit_length() > 4 * budget:  # certainly more than ``budget`` digits
        return None
    else:
        text = repr(value[:budget] if isinstance(value, str) else value)
    return text if len(text) <= budget else None


def _refuse(value: object, source: Source, field: str, expected: str) -> InputError:
    if value is MISSING:
        return InputError(source, field, f"missing (expected {expected})")
    return InputError(source, field, f"expected {expected}, got {shown(value)}")


def _bounds_text(minimum: float | None, maximum: float | None) -> str:
    def fmt(v: float) -> str:
        return f"{v:g}" if isinstance(v, float) else str(v)

    if minimum is not None and maximum is not None:
        return fmt(minimum) if minimum == maximum else f"in {fmt(minimum)}..{fmt(maximum)}"
    return f"≥ {fmt(minimum)}" if minimum is not None else f"≤ {fmt(maximum)}"


def _check_bounds(x: float, value: object, source: Source, field: str, minimum: float | None,
                  maximum: float | None, note: str) -> None:
    """Refuse ``x`` (the exact value, compared before any conversion) outside [minimum, maximum]."""
    if (minimum is not None and x < minimum) or (maximum is not None and x > maximum):
        raise InputError(source, field, f"must be {_bounds_text(minimum, maximum)}{note}, got {shown(value)}")


def number(value: object, source: Source, field: str, *, minimum: float | None = None,
           maximum: float | None = None, positive: bool = False, note: str = "") -> float:
    """A finite number (an int or float, never a bool or string), optionally ≥ ``minimum``, ≤ ``maximum``
    or > 0, as a float; ``note`` explains the bounds in the message (`` (the BIN chunk holds 12 bytes)``)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise _refuse(value, source, field, "a number")
    if isinstance(value, float | np.floating) and not math.isfinite(value):
        raise _refuse(value, source, field, "a finite number")
    if positive and not value > 0:
        raise InputError(source, field, f"must be positive{note}, got {shown(value)}")
    _check_bounds(value, value, source, field, minimum, maximum, note)  # exact: a 400-digit int does not overflow
    try:
        return float(value)
    except OverflowError:  # an int beyond float's range
        raise _refuse(value, source, field, "a number of at most 1e308") from None


def integer(value: object, source: Source, field: str, *, minimum: int | None = None,
            maximum: int | None = None, whole_floats: bool = True, note: str = "") -> int:
    """A whole number, optionally within bounds (``note`` explains them); never ``3.5``, a bool or a string.
    ``3.0`` is accepted unless ``whole_floats`` is False (glTF: an integer is written as one, ``512`` and not
    ``512.0``)."""
    expected = "a whole number" if whole_floats else "an integer, written without a fraction or exponent"
    if isinstance(value, int | np.integer) and not isinstance(value, bool):
        n = int(value)
    elif value is MISSING:
        raise _refuse(value, source, field, expected)
    else:
        x = number(value, source, field)  # not a number, or not finite: says so
        if not whole_floats or x != math.floor(x):
            raise _refuse(value, source, field, expected)
        n = int(x)
    _check_bounds(n, value, source, field, minimum, maximum, note)
    return n


def boolean(value: object, source: Source, field: str) -> bool:
    """``true`` or ``false`` (not 0, 1 or a string)."""
    if not isinstance(value, bool):
        raise _refuse(value, source, field, "true or false")
    return value


def string(value: object, source: Source, field: str, *, empty: bool = False,
           choices: Sequence[str] | None = None) -> str:
    """A string (non-empty unless ``empty``), one of ``choices`` when given."""
    if not isinstance(value, str) or (not empty and not value):
        raise _refuse(value, source, field, "a string" if empty else "a non-empty string")
    if choices is not None and value not in choices:
        want = repr(choices[0]) if len(choices) == 1 else f"one of {', '.join(repr(c) for c in choices)}"
        raise _refuse(value, source, field, want)
    return value


def json_list(value: object, source: Source, field: str, *, length: int | None = None,
              min_length: int = 0) -> list:
    """A list, of exactly ``length`` items when given, of at least ``min_length``."""
    if not isinstance(value, list):
        raise _refuse(value, source, field, "a list" if length is None else f"a list of {length}")
    if length is not None and len(value) != length:
        raise InputError(source, field, f"expected a list of {length}, got {len(value)} items")
    if len(value) < min_length:
        raise InputError(source, field, f"expected a list of at least {min_length}, got {len(value)} items")
    return value


def json_object(value: object, source: Source, field: str) -> dict:
    """A JSON object (dict)."""
    if not isinstance(value, dict):
        raise _refuse(value, source, field, "an object")
    return value


def numbers(value: object, source: Source, field: str, shape: Sequence[int | None], *,
            nullable: bool = False) -> np.ndarray:
    """Nested lists of finite numbers of exactly ``shape`` (None: any length, the same for every row) as a
    float64 array; with ``nullable``, ``null`` entries become NaN (a missing value)."""
    flat: list[float] = []
    sizes: list[int | None] = list(shape)
    expected = f"{_shape_text(shape)} numbers{' or null' if nullable else ''}"

    def walk(v: object, depth: int, at: str) -> None:
        if v is MISSING:
            raise _refuse(v, source, field, expected)
        if depth == len(sizes):
            if nullable and v is None:
                flat.append(math.nan)
            elif isinstance(v, bool) or not isinstance(v, int | float):
                raise InputError(source, field, f"expected {expected}, got {shown(v)} at {at}")
            else:
                x = float(v) if isinstance(v, float) or abs(v) < 2**1023 else math.inf  # a huge int: infinite
                if not math.isfinite(x):
                    raise InputError(source, field, f"contains a non-finite number ({shown(v)} at {at})")
                flat.append(x)
            return
        want = sizes[depth]
        if not isinstance(v, list) or (want is not None and len(v) != want):
            raise InputError(source, field, f"expected {expected}, got {_got(v)}" + (f" at {at}" if at else ""))
        if want is None:
            sizes[depth] = len(v)
        for i, item in enumerate(v):
            walk(item, depth + 1, f"{at}[{i}]")

    walk(value, 0, "")
    return np.array(flat, dtype=np.float64).reshape([s or 0 for s in sizes])


def vector(value: object, source: Source, field: str, size: int = 3) -> np.ndarray:
    """``size`` finite numbers as a float64 vector."""
    return numbers(value, source, field, (size,))


def matrix(value: object, source: Source, field: str, shape: tuple[int, int]) -> np.ndarray:
    """A list of rows of finite numbers of exactly ``shape``, as a float64 array."""
    return numbers(value, source, field, shape)


def _shape_text(shape: Sequence[int | None]) -> str:
    dims = ["N" if s is None else str(s) for s in shape]
    return "a list of " + " × ".join(dims) if len(dims) > 1 else f"a list of {dims[0]}"


def _got(value: object) -> str:
    dims, v = [], value
    while isinstance(v, list) and len(dims) < 4:
        dims.append(str(len(v)))
        v = v[0] if v else None
    return "a list of " + " × ".join(dims) if dims else shown(value)
