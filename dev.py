#!/usr/bin/env python3
"""Quick start for a fresh machine with only Python 3.11: sets up .venv, then runs the job.

    python3 dev.py run [spider run options]   # the main job on the built-in default (sim)
    python3 dev.py test [pytest options]      # the whole test suite
    python3 dev.py spider ...                 # any spider subcommand inside the venv

The venv is (re)installed when pyproject.toml changes (its hash is kept in .venv/.installed); after
an install the numba kernels are compiled into their on-disk cache (`python -m spider.cli.warmup`,
about a minute), so the first run is as fast as the second.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
EXTRAS = "real,scale,rl,dev"
PY = VENV / "bin" / "python"


def ensure_venv() -> bool:
    """The venv, (re)installed when pyproject.toml changed; True when this call installed it."""
    if sys.version_info < (3, 11):
        sys.exit(f"Python >= 3.11 is needed, this is {sys.version.split()[0]}")
    stamp = VENV / ".installed"
    want = hashlib.sha256((ROOT / "pyproject.toml").read_bytes() + EXTRAS.encode()).hexdigest()
    if stamp.exists() and stamp.read_text() == want and PY.exists():
        return False
    if not PY.exists():
        print(f"dev.py: creating {VENV}", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    print(f"dev.py: installing spider-twin[{EXTRAS}] into {VENV} (about a minute)", flush=True)
    subprocess.check_call([str(PY), "-m", "pip", "install", "-q", "--upgrade", "pip"])
    subprocess.check_call([str(PY), "-m", "pip", "install", "-q", "-e", f"{ROOT}[{EXTRAS}]"])
    stamp.write_text(want)
    return True


def compile_kernels(env: dict) -> None:
    """Fill numba's on-disk cache now (spider/cli/warmup.py), so the first run is as fast as the second.

    A failure here costs nothing but time: the kernels then compile on first use, as before."""
    code = subprocess.call([str(PY), "-m", "spider.cli.warmup"], cwd=str(ROOT), env=env)
    if code != 0:
        print(f"dev.py: warning: the kernel warm-up exited {code}; the first run compiles them instead", flush=True)


def ensure_chromium() -> None:
    """The station's browser tests drive Debian's Chromium (a test tool's own browser download fails offline)."""
    if Path("/usr/bin/chromium").exists() or not hasattr(os, "geteuid") or os.geteuid() != 0 or not Path("/usr/bin/apt-get").exists():
        return
    print("dev.py: installing chromium for the station's browser tests (apt-get)", flush=True)
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    subprocess.check_call(["apt-get", "update", "-qq"], env=env)
    subprocess.check_call(["apt-get", "install", "-y", "-qq", "chromium", "chromium-driver"], env=env)


def main() -> int:
    if len(sys.argv) < 2 or sys.argv[1] not in ("run", "test", "spider"):
        print(__doc__)
        return 2
    installed = ensure_venv()
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), BLINKA_SKIP_DEPENDENCY_CHECK="1")
    if installed:
        compile_kernels(env)
    what, rest = sys.argv[1], sys.argv[2:]
    cwd = os.getcwd()
    if what == "test":
        ensure_chromium()
        cmd, cwd = [str(PY), "-m", "pytest", *rest], str(ROOT)  # tests import tests.fakes (test-only fakes) from the root
    elif what == "run":
        cmd = [str(PY), "-m", "spider.cli", "run", *rest]
    else:
        cmd = [str(PY), "-m", "spider.cli", *rest]
    return subprocess.call(cmd, cwd=cwd, env=env)


if __name__ == "__main__":
    sys.exit(main())
