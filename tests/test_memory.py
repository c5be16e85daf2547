"""spider/session/memory.py: with the mmap threshold fixed, a large buffer freed in the middle of the heap goes back
to the OS (glibc would otherwise have raised its threshold and kept the buffer in the heap after a larger free)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_PROBE = r"""
import ctypes, json, sys
from spider.session.memory import fix_mmap_threshold

fixed = fix_mmap_threshold() if sys.argv[1] == "fix" else False
libc = ctypes.CDLL(None)
libc.malloc.restype, libc.malloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t]
libc.free.argtypes = [ctypes.c_void_p]
def rss_kb():
    return next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmRSS"))
MB = 1 << 20
libc.free(libc.malloc(16 * MB))  # glibc's dynamic threshold: now 16 MB
p = libc.malloc(8 * MB)
ctypes.memset(p, 1, 8 * MB)  # touched: resident
pins = [libc.malloc(64) for _ in range(8)]  # small blocks after it keep the heap from shrinking at its top
before = rss_kb()
libc.free(p)
print(json.dumps({"fixed": fixed, "released_kb": before - rss_kb()}))
"""


def _probe(mode: str) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", _PROBE, mode], cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_a_freed_8_mb_buffer_goes_back_to_the_os_only_with_the_threshold_fixed():
    fixed, default = _probe("fix"), _probe("default")
    assert fixed["fixed"] is True
    assert fixed["released_kb"] >= 7 * 1024  # mmapped, unmapped on free
    assert default["released_kb"] < 1024  # glibc's default: kept in the heap
