"""Physics steps with the lidar's casts at C speed: numba calls libmujoco's mj_step and mj_ray directly.

Through the Python bindings every call costs 0.5-2 us of overhead (about 3.4 us per ``mj_ray``
of which well under 1 us is the ray test), which, at ~4 rays per 2 ms step, cost more than the
rays. :func:`step_and_cast` runs a whole PWM period of steps in one call instead: after each
``mj_step`` (whose poses belong to the time before the step) it casts the samples due up to that
time. The functions come from the very libmujoco the bindings loaded (one library, one state);
``mujoco_functions`` returns None where they cannot be found, and the caller falls back to the
bindings. The numba code is cached on disk (the first use in a process still costs ~1 s to load).
Unlike the bindings, a MuJoCo *error* inside the kernel (not a warning) cannot become a Python
exception; the calls made here (mj_step on a compiled model, mj_ray with unit vectors) raise none.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import mujoco
import numba
import numpy as np


def mujoco_functions() -> tuple[object, object] | None:
    """(mj_step, mj_ray) as ctypes functions of the bindings' own libmujoco, or None if not found."""
    libs = sorted(Path(mujoco.__file__).parent.glob(f"libmujoco.so.{mujoco.__version__}"))
    if not libs:
        return None
    try:
        lib = ctypes.CDLL(str(libs[0]))
        step, ray = lib.mj_step, lib.mj_ray
    except (OSError, AttributeError):
        return None
    ptr = ctypes.c_void_p
    step.restype, step.argtypes = None, [ptr, ptr]
    ray.restype = ctypes.c_double
    ray.argtypes = [ptr, ptr, ptr, ptr, ptr, ctypes.c_ubyte, ctypes.c_int, ptr, ptr]
    return step, ray


@numba.njit(cache=True, nogil=True)  # no GIL held: a SLAM thread keeps running beside it, as beside mj_step
def step_and_cast(mj_step, mj_ray, model: int, data: int, nsteps: int, t: float, dt: float, t0: float, rate: float,
                  k: int, k_rev: int, n_rev: int, dirs: np.ndarray, xpos: np.ndarray, xmat: np.ndarray, groups: np.ndarray,
                  vec: np.ndarray, dist: np.ndarray, geom: np.ndarray, normal: np.ndarray, times: np.ndarray):
    """Up to ``nsteps`` mj_steps, each followed by the casts due up to its start time ``t`` [s].

    Sample ``k`` (counted from ``t0``, firing index ``k % n_rev``) is written to row ``k - k_rev``
    of the (2 n_rev, ...) buffers. Stops early after the step that completes the revolution
    (``k - k_rev >= n_rev``). Returns (steps done, time of the last cast [s], next sample k).
    """
    done, t_cast = 0, t
    pnt, grp = xpos.ctypes.data, groups.ctypes.data
    while done < nsteps:
        mj_step(model, data)
        done += 1
        t_cast = t
        k_end = int((t - t0) * rate + 1e-9) + 1  # samples due up to t
        while k < k_end:
            row, j = k - k_rev, k % n_rev
            for a in range(3):  # site frame -> world: vec = R dir
                vec[row, a] = xmat[a, 0] * dirs[j, 0] + xmat[a, 1] * dirs[j, 1] + xmat[a, 2] * dirs[j, 2]
            dist[row] = mj_ray(model, data, pnt, vec[row].ctypes.data, grp, 1, -1, geom[row:].ctypes.data, normal[row].ctypes.data)
            times[row] = t
            k += 1
        t += dt  # exactly as mj_step advances data.time
        if k - k_rev >= n_rev:
            break
    return done, t_cast, k


def direct_entry(*args):
    """:func:`step_and_cast` compiled for these arguments' types, as its direct entry point.

    numba's per-call type dispatch costs ~0.9 ms here with ctypes function arguments (more than
    the ten steps of a call); the compiled overload's entry point skips it (7 us). Compiles or
    loads the cache now; falls back to the dispatcher if numba's internals differ.
    """
    step_and_cast(*args[:4], 0, *args[5:])  # nsteps = 0: compiles, steps nothing
    try:
        return step_and_cast.overloads[tuple(numba.typeof(a) for a in args)].entry_point
    except (AttributeError, KeyError):
        return step_and_cast
