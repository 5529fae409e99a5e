"""The packages' layers point down: a package imports only the packages below it.

Read from the source (every `import` and `from ... import`, also inside functions), so a
late import that runs back up the layers fails here and not in a user's traceback."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Lowest first; each package may import those before it.
LAYERS = ("tasks", "costs", "rl", "deploy", "workbench")
DATA = "presets"  # shipped JSON and a locator, importable from anywhere


def _imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", LAYERS)
def test_a_package_imports_only_the_packages_below_it(package: str) -> None:
    allowed = set(LAYERS[: LAYERS.index(package) + 1]) | {DATA}
    upward = {
        f"{path.relative_to(ROOT)} imports {name}"
        for path in sorted((ROOT / package).rglob("*.py"))
        for name in _imported_packages(path) & (set(LAYERS) - allowed)
    }
    assert not upward, sorted(upward)


def test_the_presets_package_imports_no_layer() -> None:
    for path in (ROOT / DATA).rglob("*.py"):
        assert not _imported_packages(path) & set(LAYERS), path


# workbench's own parts, lowest first; `presets` is workbench/presets.py, the preset schema.
WORKBENCH_LAYERS = ("planning", "presets", "collection", "pipeline", "experiments", "ui", "benches", "cli")


def _workbench_part(path: Path) -> str:
    relative = path.relative_to(ROOT / "workbench")
    return relative.parts[0] if len(relative.parts) > 1 else relative.stem


@pytest.mark.parametrize("part", WORKBENCH_LAYERS)
def test_a_part_of_the_workbench_imports_only_the_parts_below_it(part: str) -> None:
    allowed = set(WORKBENCH_LAYERS[: WORKBENCH_LAYERS.index(part) + 1])
    folder = ROOT / "workbench"
    files = sorted(folder.joinpath(part).rglob("*.py")) if (folder / part).is_dir() else [folder / f"{part}.py"]
    upward = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                modules = [node.module or ""]
            else:
                continue
            for module in modules:
                target = module.split(".")[1] if module.startswith("workbench.") else None
                if target in WORKBENCH_LAYERS and target not in allowed:
                    upward.add(f"{path.relative_to(ROOT)} imports workbench.{target}")
    assert not upward, sorted(upward)
