"""The data flow runs one way: capture → model → render → export; eval and cli sit on top."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "strata"
ORDER = ["capture", "model", "render", "export"]


def imported_layers(path: Path) -> set[str]:
    layers = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""] if isinstance(node, ast.ImportFrom) else []
        for name in names:
            parts = name.split(".")
            if parts[0] == "strata" and len(parts) > 1:
                layers.add(parts[1])
    return layers


@pytest.mark.parametrize("layer", ORDER)
def test_lower_layers_never_import_higher_ones(layer):
    higher = set(ORDER[ORDER.index(layer) + 1:]) | {"eval", "cli"}
    for path in (PACKAGE / layer).rglob("*.py"):
        assert not imported_layers(path) & higher, f"{path.relative_to(PACKAGE)} imports a higher layer"
