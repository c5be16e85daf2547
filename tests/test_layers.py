"""The layer rules of DESIGN.md, checked on the import statements of gait/, slam/ and nav/."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = ("mujoco", "dm_control", "board", "busio", "spider_sim", "spider_real", "serial")


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", ["gait", "slam", "nav", "localization"])
def test_core_libraries_import_no_simulator_hardware_or_backend(package):
    for path in (ROOT / package).rglob("*.py"):
        bad = {m for m in imported_modules(path) if m in FORBIDDEN or m.startswith("adafruit")}
        assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_gait_does_not_depend_on_the_spider_package():
    for path in (ROOT / "gait").rglob("*.py"):
        assert "spider" not in imported_modules(path), f"{path.relative_to(ROOT)} imports spider"
