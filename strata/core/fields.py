"""Typed fields of parsed input: the one place that decides what a number, a whole number, a vector, a matrix,
a string, a list or an object is, for every reader (JSON files, option values).

JSON and Python are both lenient where a field is not: ``true`` is an ``int``, ``"1.5"`` converts with
``float``, ``1e999`` parses as infinity, and numpy turns a list of strings into numbers. Each function here
takes the parsed value and the place it came from, and returns it typed or raises
:class:`~strata.core.errors.InputError` ``(source, field, message)`` naming the field: a bool or a string is
never a number, a number is finite, a whole number has no fraction, an array has exactly the shape asked for.
Pass :data:`MISSING` (``d.get(key, MISSING)``) for an absent key to get "missing" as the message.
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
    """A short repr of a bad value for an error message (non-finite floats as JSON would spell them)."""
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if math.isnan(value) else "Infinity" if value > 0 else "-Infinity"
    text = "nothing" if value is MISSING else repr(value)
    if len(text) > limit and isinstance(value, list | dict):
        return f"a list of {len(value)}" if isinstance(value, list) else f"an object of {len(value)} keys"
    return text if len(text) <= limit else text[:limit - 1] + "…"


def _refuse(value: object, source: Source, field: str, expected: str) -> InputError:
    if value is MISSING:
        return InputError(source, field, f"missing (expected {expected})")
    return InputError(source, field, f"expected {expected}, got {shown(value)}")


def number(value: object, source: Source, field: str, *, minimum: float | None = None,
           maximum: float | None = None, positive: bool = False) -> float:
    """A finite number (an int or float, never a bool or string), optionally ≥ ``minimum``, ≤ ``maximum``
    or > 0."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise _refuse(value, source, field, "a number")
    try:
        x = float(value)
    except OverflowError:  # an int beyond float's range
        raise _refuse(value, source, field, "a number of at most 1e308") from None
    if not math.isfinite(x):
        raise _refuse(value, source, field, "a finite number")
    if positive and not x > 0:
        raise InputError(source, field, f"must be positive, got {shown(value)}")
    if minimum is not None and x < minimum:
        raise InputError(source, field, f"must be ≥ {minimum:g}, got {shown(value)}")
    if maximum is not None and x > maximum:
        raise InputError(source, field, f"must be ≤ {maximum:g}, got {shown(value)}")
    return x


def integer(value: object, source: Source, field: str, *, minimum: int | None = None,
            maximum: int | None = None) -> int:
    """A whole number (``3`` or ``3.0``; not ``3.5``, a bool or a string), optionally within bounds."""
    if isinstance(value, int | np.integer) and not isinstance(value, bool):
        n = int(value)
    else:
        x = number(value, source, field)
        if x != math.floor(x):
            raise _refuse(value, source, field, "a whole number")
        n = int(x)
    if minimum is not None and n < minimum:
        raise InputError(source, field, f"must be ≥ {minimum}, got {shown(value)}")
    if maximum is not None and n > maximum:
        raise InputError(source, field, f"must be ≤ {maximum}, got {shown(value)}")
    return n


def string(value: object, source: Source, field: str, *, empty: bool = False) -> str:
    """A string (non-empty unless ``empty``)."""
    if not isinstance(value, str) or (not empty and not value):
        raise _refuse(value, source, field, "a string" if empty else "a non-empty string")
    return value


def json_list(value: object, source: Source, field: str, *, length: int | None = None) -> list:
    """A list, of exactly ``length`` items when given."""
    if not isinstance(value, list):
        raise _refuse(value, source, field, "a list" if length is None else f"a list of {length}")
    if length is not None and len(value) != length:
        raise InputError(source, field, f"expected a list of {length}, got {len(value)} items")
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
