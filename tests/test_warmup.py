"""spider/cli/warmup.py: after ``compile_kernels()`` every numba kernel is compiled (or is compiled inside one
that is), and a run after it compiles nothing new: numba's on-disk cache gains no file."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("slam", "nav", "localization", "spider_sim", "se2", "gait")
_PROBE = r"""
import importlib, json, sys
from pathlib import Path
from numba.core.registry import CPUDispatcher
from spider.cli.warmup import compile_kernels

compile_kernels()
uncompiled = []
for pkg in sys.argv[1].split(","):
    for p in sorted(Path(pkg).rglob("*.py")):
        name = ".".join(p.with_suffix("").parts).removesuffix(".__init__")
        for attr, v in vars(importlib.import_module(name)).items():
            if isinstance(v, CPUDispatcher) and v.__module__ == name and not v.signatures:
                uncompiled.append(attr)
print(json.dumps(uncompiled))
"""


def _kernel_callees() -> set[str]:
    """Names called inside the body of some numba kernel of ours (such a callee is compiled into its caller)."""
    names: set[str] = set()
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.FunctionDef) and any("njit" in ast.unparse(d) for d in node.decorator_list):
                    names.update(c.func.id for c in ast.walk(node) if isinstance(c, ast.Call) and isinstance(c.func, ast.Name))
    return names


def _cache_files(cache: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(cache)): (p.stat().st_size, p.stat().st_mtime_ns) for p in cache.rglob("*") if p.is_file()}


def test_after_the_warm_up_every_kernel_is_compiled_and_a_run_compiles_nothing_new(tmp_path):
    cache = tmp_path / "numba-cache"  # a cache of its own: everything is compiled from scratch here
    env = dict(os.environ, PYTHONPATH=str(ROOT), MUJOCO_GL="egl", BLINKA_SKIP_DEPENDENCY_CHECK="1", NUMBA_CACHE_DIR=str(cache))
    warm = subprocess.run([sys.executable, "-c", _PROBE, ",".join(PACKAGES)], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=1200)
    assert warm.returncode == 0, warm.stderr[-3000:]
    uncompiled = json.loads(warm.stdout.splitlines()[-1])
    callees = _kernel_callees()
    assert [k for k in uncompiled if k not in callees] == []  # a kernel called from Python that the warm-up missed
    before = _cache_files(cache)
    assert sum(p.endswith(".nbc") for p in before) >= 40
    run = subprocess.run([sys.executable, "-m", "spider.cli.main", "run", "--duration", "5", "--out", str(tmp_path / "run"),
                          "--quiet"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    after = _cache_files(cache)
    assert {p: v for p, v in after.items() if before.get(p) != v} == {}  # nothing compiled, nothing re-saved
