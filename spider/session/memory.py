"""Memory of long SLAM processes: large freed buffers go back to the operating system.

`spider slam` and `spider localize` call ``fix_mmap_threshold()`` before they load a log; so does
scripts/bench_slam.py, so the README's peak-memory numbers are the product's.
"""

from __future__ import annotations

M_MMAP_THRESHOLD = -3  # glibc's mallopt parameter number (malloc.h)
MMAP_THRESHOLD_BYTES = 128 * 1024  # glibc's initial default, kept instead of letting it grow


def fix_mmap_threshold(threshold_bytes: int = MMAP_THRESHOLD_BYTES) -> bool:
    """Fix glibc's mmap threshold (mallopt M_MMAP_THRESHOLD) so freed large buffers go back to the OS.

    Why: glibc raises the threshold to the size of every mmapped block freed (up to 32 MB), after which
    the loop-closure search's precomputed grids and rebuilt submaps (5-30 MB each, allocated and freed
    all run long) come from the heap and stay there, fragmented over the threads' arenas: on the
    Freiburg hospital log `spider slam` then peaks at 1.3-1.5 GB instead of under 1 GB. Setting the
    threshold also switches the dynamic raise off. Returns False where there is no glibc (nothing
    changes there), True when it took effect.
    """
    import ctypes

    try:
        return bool(ctypes.CDLL(None).mallopt(M_MMAP_THRESHOLD, int(threshold_bytes)))
    except (OSError, AttributeError):  # no mallopt: not glibc (musl, macOS, Windows)
        return False
