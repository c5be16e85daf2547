"""On-disk cache of kinematic stress walks (spider_eval.stress.KinematicRecord), so SLAM can be re-run alone.

A record is a pure function of the building, the walk's parameters, the seed and the code and robot
description that cast the lidar and move the body; the key hashes all of these (the building's raster,
route and spawn, the parameters, the source of the modules that produce a record and the code of the
recording functions, the robot description files, the MuJoCo, NumPy and Python versions), so a change
to any of them makes a new entry and an old one is never read for new inputs. The SLAM side is not in the key: it is what gets re-run.
One compressed npz per record; written to a temporary name and renamed (two workers may race).
"""

from __future__ import annotations

import hashlib
import json
import marshal
import os
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# modules whose code decides what a recorded walk contains (scene, body, lidar, route motion, the plan)
_SOURCES = ("spider_sim/lidar.py", "spider_sim/lidar_kernel.py", "spider_sim/scene.py", "spider_sim/robot.py",
            "spider_sim/spider_model.py", "spider_sim/worlds/world.py", "spider_sim/worlds/buildings.py", "spider/robot/description.py")
_FIELDS = ("stamps", "angles", "ranges", "offsets", "quality", "truth", "spread_z", "noise_z")


def _code_digest() -> str:
    import mujoco

    from spider_eval import stress

    h = hashlib.sha256()
    for rel in _SOURCES:
        h.update(rel.encode())
        h.update((ROOT / rel).read_bytes())
    # the code objects as loaded (not their text: a long-lived worker reading a file edited since its import
    # would hash lines that are not its code); line numbers are in them, so an edit above them is a miss, never a hit
    for fn in (stress.record_kinematic, stress.route_motion, stress._pose_at, stress._yaw_quat, stress._world):
        h.update(marshal.dumps(fn.__code__))
    for f in sorted((ROOT / "models").rglob("*")):
        if f.is_file():
            h.update(str(f.relative_to(ROOT)).encode())
            h.update(f.read_bytes())
    h.update(f"mujoco {mujoco.__version__} numpy {np.__version__} python {sys.version}".encode())
    return h.hexdigest()


def record_key(building, seed: int, params: dict) -> str:  # noqa: ANN001
    """Hex key of the record of ``building`` walked with ``seed`` and the walk's keyword ``params``."""
    h = hashlib.sha256()
    h.update(_code_digest().encode())
    h.update(json.dumps({"name": building.name, "seed": int(seed), "spawn": list(map(float, building.spawn)),
                         "params": {k: params[k] for k in sorted(params)}}, sort_keys=True).encode())
    for a in (building.grid.data, np.asarray(building.route, dtype=float),
              np.asarray(building.grid.origin, dtype=float), np.float64(building.grid.resolution)):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:24]


def cached_record(building, seed: int, cache_dir: Path | None, **params):  # noqa: ANN001, ANN201
    """The KinematicRecord of this walk: read from cache_dir if there, else walked (and stored); no cache when None.

    Returns (record, hit: bool).
    """
    from spider_eval.stress import KinematicRecord, record_kinematic

    if cache_dir is None:
        return record_kinematic(building, seed, **params), False
    cache_dir = Path(cache_dir)
    path = cache_dir / f"{building.name}-s{seed}-{record_key(building, seed, params)}.npz"
    if path.is_file():
        with np.load(path) as z:
            arrays = {k: z[k] for k in _FIELDS}
            sim_s, wall_s = float(z["sim_s"]), float(z["wall_s"])
        return KinematicRecord(**arrays, sim_s=sim_s, wall_s=wall_s), True
    rec = record_kinematic(building, seed, **params)
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.npz")
    np.savez_compressed(tmp, **{k: getattr(rec, k) for k in _FIELDS}, sim_s=rec.sim_s, wall_s=rec.wall_s)
    os.replace(tmp, path)
    return rec, False
