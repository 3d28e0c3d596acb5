"""Reading JSON files with errors that name the file: the one JSON reader every layer uses."""

from __future__ import annotations

import json
from pathlib import Path

from strata.core.errors import InputError


def read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, "file", "not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, "JSON", f"not valid JSON ({exc})") from None
