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


BACKENDS = ("spider_sim", "spider_real", "mujoco", "dm_control", "board", "busio", "serial", "adafruit_")
_PROBE = r"""
import importlib, json, sys
from pathlib import Path

backends = tuple(sys.argv[1].split(","))
def loaded():
    return {n.split(".")[0] for n in sys.modules if n.split(".")[0] in backends or n.startswith("adafruit_")}
found = {}
names = sorted(".".join(p.with_suffix("").parts).removesuffix(".__init__") for p in Path("spider").rglob("*.py") if p.name != "__main__.py")
for name in names:
    before = loaded()
    importlib.import_module(name)
    new = loaded() - before
    if new:
        found[name] = sorted(new)
import spider.cli.main
spider.cli.main.build_parser()  # imports every command module, as `spider --help` does
if loaded() - {m for ms in found.values() for m in ms}:
    found["spider.cli.main.build_parser()"] = sorted(loaded())
print(json.dumps({"modules": names, "backends": found}))
"""


def test_the_spider_core_imports_backends_only_lazily():
    """Importing any spider module (cli, loop, hal, link, ...) in a fresh interpreter loads no backend:
    `spider --help`, the station and the tests stay fast and work without MuJoCo or the Pi's libraries."""
    import json
    import os
    import subprocess
    import sys

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", _PROBE, ",".join(BACKENDS)], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=300, check=True).stdout
    result = json.loads(out)
    assert {"spider.cli.main", "spider.runtime.loop", "spider.robot.hal", "spider.link.station", "spider.cli.run"} <= set(result["modules"])
    assert result["backends"] == {}, f"backends loaded at import (module that first pulled each in): {result['backends']}"


def test_scripts_do_not_import_from_tests():
    """Benchmarks and tools use the package (its harnesses and emulators), never the test suite."""
    root = Path(__file__).resolve().parents[1]
    offenders = []
    for path in sorted((root / "scripts").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            offenders += [f"{path.name}: {n}" for n in names if n == "tests" or n.startswith("tests.")]
        if '"tests"' in path.read_text() or "/ \"tests\"" in path.read_text():
            offenders.append(f"{path.name}: puts tests/ on sys.path")
    assert not offenders, offenders
