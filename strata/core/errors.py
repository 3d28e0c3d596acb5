"""The one error type for bad user input.

Every reader and command raises :class:`InputError` naming the offending file and field; the CLI prints it
as one line and exits 2. Outputs are planned and written by :mod:`strata.core.outputs`.
"""

from __future__ import annotations

import os


class InputError(ValueError):
    """Bad input: ``source`` (a file, folder or option) and ``field`` say where, ``message`` says what."""

    def __init__(self, source: str | os.PathLike, field: str, message: str):
        self.source = str(source)
        self.field = field
        self.message = message
        super().__init__(f"{self.source}: {field}: {message}")

