"""Typed, range-checked access to a parsed JSON document along its paths, for readers of files nobody vouches
for (the .glb reader).

Reads nothing itself: a :class:`JsonNode` is one value of an already parsed document together with its JSON
path (``bufferViews[7].byteLength``) and the file it came from. Its accessors are the field rules of
:mod:`strata.core.fields` (a number is a JSON number and finite, bounds are checked on the exact value, a bad
value is shown by :func:`~strata.core.fields.shown`) with the path as the field, so the error is one line that
says which field is wrong and how. Two things are its own: an integer is written as one (``512``, not
``512.0`` nor ``5.12e2``, as glTF requires), and a missing member is reported as missing unless the caller
gives a default.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from strata.core import fields
from strata.core.errors import InputError
from strata.core.fields import MISSING


class JsonNode:
    """``value`` (as parsed, or :data:`~strata.core.fields.MISSING`) at JSON ``path`` in file ``source``."""

    __slots__ = ("path", "source", "value")

    def __init__(self, value: object, path: str, source: str | os.PathLike) -> None:
        self.value = value
        self.path = path
        self.source = source

    @property
    def field(self) -> str:
        """The path as an error's field (``JSON`` for the document itself)."""
        return self.path or "JSON"

    def error(self, message: str) -> InputError:
        """An :class:`InputError` naming this node's path (raise it)."""
        return InputError(self.source, self.field, message)

    @property
    def present(self) -> bool:
        return self.value is not MISSING

    def _absent(self, default: object) -> bool:
        """Whether the member is missing and the caller's ``default`` stands in for it."""
        return self.value is MISSING and default is not MISSING

    # ------------------------------------------------------------------------------------------- containers

    def object(self) -> dict:
        return fields.json_object(self.value, self.source, self.field)

    def has(self, key: str) -> bool:
        """Whether this object has member ``key`` (InputError if this is not an object)."""
        return key in self.object()

    def member(self, key: str) -> JsonNode:
        """The member ``key`` of this object (possibly missing: its accessors report that)."""
        return JsonNode(self.object().get(key, MISSING), f"{self.path}.{key}" if self.path else key, self.source)

    def items(self, length: int | None = None, min_length: int = 0) -> list[JsonNode]:
        """The elements of this list: exactly ``length`` of them when given, at least ``min_length``."""
        values = fields.json_list(self.value, self.source, self.field, length=length, min_length=min_length)
        return [JsonNode(v, f"{self.path}[{i}]", self.source) for i, v in enumerate(values)]

    # ------------------------------------------------------------------------------------------- scalars

    def integer(self, lo: int | None = None, hi: int | None = None, default: int | object = MISSING,
                note: str = "") -> int:
        """An integer written as one, in lo..hi (``note`` explains the bound in the message)."""
        if self._absent(default):
            return default
        return fields.integer(self.value, self.source, self.field, minimum=lo, maximum=hi, whole_floats=False,
                              note=note)

    def number(self, lo: float | None = None, hi: float | None = None, default: float | object = MISSING,
               note: str = "") -> float:
        """A finite number in [lo, hi], as a float."""
        if self._absent(default):
            return default
        return fields.number(self.value, self.source, self.field, minimum=lo, maximum=hi, note=note)

    def string(self, choices: Sequence[str] | None = None, default: str | object = MISSING) -> str:
        """A string (possibly empty), one of ``choices`` when given."""
        if self._absent(default):
            return default
        return fields.string(self.value, self.source, self.field, empty=True, choices=choices)

    def boolean(self, default: bool | object = MISSING) -> bool:
        if self._absent(default):
            return default
        return fields.boolean(self.value, self.source, self.field)

    def index(self, count: int, what: str) -> int:
        """An index into the file's list ``what`` of ``count`` entries."""
        if count == 0:
            v = self.integer()
            raise self.error(f"index {v} into {what}, but the file has no {what}")
        return self.integer(0, count - 1, note=f" (an index into {what})")
