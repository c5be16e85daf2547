"""Compile every numba kernel of the stack ahead of the first run, into numba's on-disk cache.

Every kernel is ``@numba.njit(cache=True)``: compiled once per argument types, then loaded from
``__pycache__`` in a fraction of a second. From a fresh clone the first `spider run` would otherwise
spend about 20 s compiling (32.9 s against about 10 s for the second run). ``dev.py`` calls
``compile_kernels()`` after it (re)installs the venv, so the first run is as fast as the second.

Why tiny runs of the commands themselves, not calls of each kernel: numba compiles per argument
types, and the product's own code paths call the kernels with the types a real run uses (the
test checks that a run after the warm-up compiles nothing new). Off the default path: exploration
and goals (planner, frontiers, obstacle layer, coverage), localisation on a saved map (AMCL, global
localisation, both refinements), finished submaps (300 scans of the Intel log: compaction, the
loop-closure search, the pose graph's solver). spider_eval's kernels (evaluation only)
are not warmed.

    python -m spider.cli.warmup        # what dev.py runs; prints the seconds it took
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path


def _spider(*argv: str) -> None:
    """One `spider` command in this process, its summary swallowed; a failure is an error of the warm-up."""
    from spider.cli.main import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        code = main(list(argv))
    if code > 128:  # a stop signal ended it (spider/robot/lifecycle.py)
        raise KeyboardInterrupt
    if code != 0:
        raise RuntimeError(f"warm-up: spider {' '.join(argv)} exited {code}:\n{out.getvalue()[-2000:]}")


def compile_kernels() -> float:
    """Run each kernel once through short sim runs (mapping, exploring, localising) and an offline
    localisation with ICP refinement; returns the wall seconds it took."""
    from spider.session.backends import step_sim_env
    from spider.session.realtime import warm_up_slam

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="spider-warmup-") as tmp:
        d = Path(tmp)
        # the default run's path: the sim's lidar, SLAM in step, the map, the outputs; and a recording to replay
        _spider("run", "--world", "room", "--duration", "3", "--out", str(d / "map"), "--record", str(d / "run.mcap"), "--quiet")
        # navigation: exploring plans, finds frontiers, marks obstacles, scores coverage (the sim's evaluation)
        _spider("run", "--world", "room", "--explore", "--duration", "6", "--out", str(d / "explore"), "--quiet")
        # localisation on a saved map, spread over it (global) and offline with ICP refinement
        _spider("run", "--world", "room", "--map", str(d / "map" / "map.yaml"), "--global", "--duration", "2",
                "--out", str(d / "global"), "--quiet")
        for refine in ("icp", "field"):
            _spider("localize", str(d / "run.mcap"), "--map", str(d / "map" / "map.yaml"), "--refine", refine,
                    "--out", str(d / f"loc-{refine}"), "--quiet")
        # long enough to finish submaps (compaction, loop-closure search, the pose graph): 300 scans of a CARMEN log
        log = Path(__file__).resolve().parents[2] / "data" / "datasets" / "intel.log.gz"
        if log.is_file():  # in a clone; an installed wheel has no data/
            _spider("slam", str(log), "--max-scans", "300", "--out", str(d / "slam"), "--quiet")
        warm_up_slam()  # the pose graph's solver (a 3 s run closes no loop) and the matcher's threaded path
        step_sim_env()  # the Gymnasium envs' compiled physics step and readout (spider_sim/envs)
    return time.perf_counter() - t0


def main() -> int:
    print("spider: compiling the numba kernels into their on-disk cache (once after install)", flush=True)
    try:
        seconds = compile_kernels()
    except KeyboardInterrupt:
        print("spider: warm-up interrupted; the kernels not compiled yet compile on first use", flush=True)
        return 130
    print(f"spider: kernels ready in {seconds:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
