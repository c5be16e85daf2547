"""The layer rules of docs/design.md, checked on the import statements (module level and lazy) of every package."""

import ast
import sys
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


# ---- the layers of spider/ (docs/design.md) -----------------------------------------------------
OURS = ("se2", "gait", "slam", "nav", "localization", "spider", "spider_sim", "spider_real", "spider_eval")


def imports_of(path: Path) -> list[tuple[str, bool]]:
    """Every import of one of our packages in ``path``: (module, at module level)."""
    tree = ast.parse(path.read_text())
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]  # `from spider import x` names spider.x
        else:
            continue
        out += [(n, id(node) in top) for n in names if n.split(".")[0] in OURS]
    return out


def files_of(package: str) -> list[Path]:
    return sorted((ROOT / package.replace(".", "/")).rglob("*.py"))


def under(module: str, *prefixes: str) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def offenders(package: str, allowed: tuple[str, ...], lazy_too: bool = True) -> list[str]:
    """Imports of our packages in ``package`` outside ``allowed`` (itself always allowed)."""
    bad = []
    for path in files_of(package):
        for mod, top in imports_of(path):
            if (top or lazy_too) and not under(mod, package, *allowed):
                bad.append(f"{path.relative_to(ROOT)}: {mod}")
    return bad


SHARED = ("spider.errors", "spider.paths")


def test_spider_robot_imports_only_se2_gait_and_the_shared_modules():
    assert not offenders("spider.robot", ("se2", "gait", *SHARED))


def test_spider_runtime_adds_only_spider_robot():
    """The loop does not know who estimates or navigates: no slam, nav, localization or backend."""
    assert not offenders("spider.runtime", ("se2", "gait", "spider.robot", *SHARED))


def test_estimators_navigation_observers_link_and_twin_stay_apart():
    """Each may use the pure libraries, spider.robot and spider.runtime, never one another, the session, station or CLI
    (the shadow twin gets its predictor and diagnosis from the session: it never names a backend)."""
    parts = ("spider.estimators", "spider.navigation", "spider.observers", "spider.link", "spider.twin")
    base = ("se2", "gait", "slam", "nav", "localization", "spider.robot", "spider.runtime", *SHARED)
    bad = [b for p in parts for b in offenders(p, base)]
    assert not bad, bad


def test_adaptation_is_a_library_over_the_pure_layers_spider_robot_and_spider_runtime():
    """MAP-Elites, the GP and ITE know no session, station, CLI, estimator, observer or backend: trials are run for them."""
    base = ("se2", "gait", "slam", "nav", "localization", "spider.robot", "spider.runtime", *SHARED)
    assert files_of("spider.adaptation")
    bad = offenders("spider.adaptation", base)
    assert not bad, bad


def test_only_the_backend_opener_and_serve_calibrate_name_the_backends_and_only_lazily():
    allowed_files = {"spider/session/backends.py", "spider/cli/serve.py", "spider/cli/calibrate.py"}
    bad = []
    for path in files_of("spider"):
        rel = str(path.relative_to(ROOT))
        for mod, top in imports_of(path):
            if under(mod, "spider_sim", "spider_real") and (rel not in allowed_files or top):
                bad.append(f"{rel}: {mod}{' (at import)' if top else ''}")
    assert not bad, bad


def test_the_backends_import_only_spider_robot_and_the_shared_modules():
    """spider_sim and spider_real implement the contract: spider.robot, errors/paths, gait, slam's map I/O."""
    for package in ("spider_sim", "spider_real"):
        bad = [b for b in offenders(package, ("se2", "gait", "slam.map_io", "spider.robot", *SHARED))]
        assert not bad, bad


def test_nothing_in_the_product_imports_spider_eval_but_the_eval_command_lazily():
    bad = []
    for package in ("spider", "spider_sim", "spider_real", "gait", "slam", "nav", "localization", "se2"):
        for path in files_of(package):
            rel = str(path.relative_to(ROOT))
            for mod, top in imports_of(path):
                if under(mod, "spider_eval") and (rel != "spider/cli/eval.py" or top):
                    bad.append(f"{rel}: {mod}")
    assert not bad, bad


SIM_TRUTH = {"true_pose", "true_pose_3d", "collisions", "teleport", "place_box", "foot_sites"}


def test_the_sims_truth_methods_are_called_only_by_the_sim_the_truth_provider_and_evaluation():
    bad = []
    for path in files_of("spider"):
        rel = str(path.relative_to(ROOT))
        if rel == "spider/runtime/truth.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in SIM_TRUTH:
                bad.append(f"{rel}:{node.lineno}: .{node.func.attr}()")
    assert not bad, bad


def test_a_forbidden_import_is_caught(tmp_path, monkeypatch):
    """The rules above can fail: a runtime module that imports slam is reported."""
    pkg = tmp_path / "spider" / "runtime"
    pkg.mkdir(parents=True)
    (pkg / "bad.py").write_text("def f():\n    from slam import SlamEngine\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert offenders("spider.runtime", ("spider.robot",)) == ["spider/runtime/bad.py: slam", "spider/runtime/bad.py: slam.SlamEngine"]
