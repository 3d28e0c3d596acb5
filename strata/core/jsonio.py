"""Reading JSON files with errors that name the file: the one JSON reader every layer uses.

A document nested too deeply for the parser is an :class:`InputError`, not a ``RecursionError``. Python
accepts the literals ``NaN``, ``Infinity`` and ``-Infinity``, which JSON does not have, and reads ``1e999`` as
infinity; they are refused where a reader takes the value, by :mod:`strata.core.fields`, which names the field
("expected a finite number, got NaN").
"""

from __future__ import annotations

import json
from pathlib import Path

from strata.core.errors import InputError


def read_json(path: Path) -> object:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "file", "not found") from None
    except UnicodeDecodeError as exc:
        raise InputError(path, "JSON", f"not valid JSON (not UTF-8 text: {exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise InputError(path, "file", f"unreadable ({exc.strerror or exc})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, "JSON", f"not valid JSON ({exc})") from None
    except ValueError as exc:  # an integer of more digits than Python converts
        raise InputError(path, "JSON", f"not readable JSON ({' '.join(str(exc).split(';')[0].split())})") from None
    except RecursionError:
        raise InputError(path, "JSON", "lists or objects nested too deeply to parse; no Strata file nests more "
                         "than a few levels") from None
