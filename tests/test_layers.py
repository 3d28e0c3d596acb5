"""The map is true: data flows one way through the layers, and no module reaches into another's privates.

    core → capture → model → render → exchange → {eval, synthetic, apps} → cli

Each layer may import the layers before it; eval, synthetic and apps stand side by side (none imports another);
only cli (and ``python -m strata``) imports them all; the root package (its version) is open to every layer.
A name starting with ``_`` is its module's own: another module importing it, or reaching it as
``module._name``, fails here; what two modules share is made public.
"""

from __future__ import annotations

import ast
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "strata"
ORDER = ["core", "capture", "model", "render", "exchange"]
SIDE_BY_SIDE = ["eval", "synthetic", "apps"]
ALLOWED = {layer: set(ORDER[:i]) for i, layer in enumerate(ORDER)}
ALLOWED |= {layer: set(ORDER) for layer in SIDE_BY_SIDE}


def _strata_imports(tree: ast.AST) -> list[tuple[str, list[str]]]:
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.startswith("strata")]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("strata"):
            out.append((node.module, [a.name for a in node.names]))
    return out


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_subpackage_has_a_place_on_the_map():
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert packages == {*ORDER, *SIDE_BY_SIDE, "cli"}


@pytest.mark.parametrize("layer", [*ORDER, *SIDE_BY_SIDE])
def test_each_layer_imports_only_the_layers_before_it(layer):
    for path in (PACKAGE / layer).rglob("*.py"):
        for module, _ in _strata_imports(ast.parse(path.read_text())):
            used = _layer(module)
            assert used in ALLOWED[layer] | {layer, None}, f"{path.relative_to(ROOT)} imports {module}"


def _private_uses(path: Path) -> list[str]:
    """``from strata.x import _y`` and ``alias._y`` where alias names a strata module (dunders allowed)."""
    tree = ast.parse(path.read_text())
    found, module_aliases = [], set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            module_aliases |= {a.asname or a.name.split(".")[0] for a in node.names if a.name.startswith("strata")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("strata"):
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    found.append(f"from {node.module} import {a.name}")
                elif importlib.util.find_spec(f"{node.module}.{a.name}") if _is_package(node.module) else False:
                    module_aliases.add(a.asname or a.name)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
            if isinstance(node.value, ast.Name) and node.value.id in module_aliases:
                found.append(f"{node.value.id}.{node.attr}")
    return found


def _is_package(module: str) -> bool:
    spec = importlib.util.find_spec(module)
    return spec is not None and spec.submodule_search_locations is not None


@pytest.mark.parametrize("tree", ["strata", "tests", "bench"])
def test_no_module_imports_another_modules_private_names(tree):
    offenders = {str(p.relative_to(ROOT)): uses for p in (ROOT / tree).rglob("*.py") if (uses := _private_uses(p))}
    assert not offenders, offenders


def test_the_private_name_check_catches_both_forms(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("from strata.render.software import _interpolate\nfrom strata.render import software\n"
                   "software._shade_material\n")
    assert _private_uses(bad) == ["from strata.render.software import _interpolate", "software._shade_material"]
