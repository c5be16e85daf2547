"""Replay global SLAM over a cached front end: iterate on loop closure in a minute, not a full run (one JSON object).

The front end (preprocess + local SLAM) does not depend on the pose graph, so its keyframes (local
result, match points, the submaps with their final grids) are recorded once per log and config and
global SLAM (slam/global_slam.py: loop search, wide tier, place recognition, optimisation) is replayed
over them: the same trajectory to the float as a full run of the same code. The cache is a pickle
(a few hundred MB for the hospital); re-record it when the front end or its config changes.

  python scripts/replay_global_slam.py record data/datasets/fr-clinic.log.gz /tmp/fr.pkl
  python scripts/replay_global_slam.py replay /tmp/fr.pkl data/datasets/fr-clinic.relations

``replay`` prints the relations error, the error of each loop group (relations more than 1000 s apart,
split where t2 jumps by more than 100 s), the odometry's, and the global SLAM's CPU seconds.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def record(log: Path, cache: Path) -> dict:
    """Run the CARMEN preset over ``log``; pickle each keyframe's front-end output and each scan's anchor."""
    import numpy as np
    from tqdm import tqdm

    from slam import SlamConfig, SlamEngine
    from slam.carmen import load_log

    scans, _ = load_log(log)
    engine = SlamEngine(SlamConfig.for_carmen(), initial_pose=np.zeros(3))
    keyframes = []
    add = engine.glob.add

    def recording_add(res, match_pts):  # noqa: ANN001, ANN202
        keyframes.append((res, match_pts))
        return add(res, match_pts)

    engine.glob.add = recording_add
    cpu0 = time.process_time()
    for scan in tqdm(scans, desc="front end", unit="scan", file=sys.stderr, mininterval=1.0):
        engine.add_scan(scan, odom_pose=scan.odom_pose)
    engine.finish()
    cpu = time.process_time() - cpu0
    data = {"keyframes": keyframes, "stamps": np.asarray(engine._stamps), "anchor": np.asarray(engine._anchor),
            "rel": np.asarray(engine._rel), "odom": np.array([s.odom_pose for s in scans]),
            "data_s": float(scans[-1].stamp - scans[0].stamp)}
    with open(cache, "wb") as f:
        pickle.dump(data, f, protocol=pickle.HIGHEST_PROTOCOL)
    return {"cache": str(cache), "keyframes": len(keyframes), "scans": len(scans), "full_run_cpu_s": cpu}


def loop_groups(rel, far_s: float = 1000.0, gap_s: float = 100.0) -> list:  # noqa: ANN001
    """Index arrays of the relations more than ``far_s`` apart, split where their t2 jumps by > gap_s."""
    import numpy as np

    far = np.flatnonzero(np.abs(rel[:, 1] - rel[:, 0]) > far_s)
    far = far[np.argsort(rel[far, 1])]
    groups, cur = [], []
    for i in far:
        if cur and rel[i, 1] - rel[cur[-1], 1] > gap_s:
            groups.append(np.array(cur))
            cur = []
        cur.append(i)
    return groups + ([np.array(cur)] if cur else [])


def replay(cache: Path, relations: Path, changes: dict | None = None) -> dict:
    """Global SLAM (the CARMEN preset, with ``changes`` to its loop_closure section) over the cached keyframes."""
    import numpy as np

    import se2
    from slam import SlamConfig
    from slam.evaluation import relations_error
    from slam.global_slam import GlobalSlam

    with open(cache, "rb") as f:
        data = pickle.load(f)
    cfg = SlamConfig.for_carmen().loop_closure
    if changes:
        import dataclasses

        cfg = dataclasses.replace(cfg, **changes)
    glob = GlobalSlam(cfg)
    cpu0 = time.process_time()
    for res, pts in data["keyframes"]:
        glob.add(res, pts)
    glob.release_search_memory()
    glob.optimize(SlamConfig.for_carmen().loop_closure.final_iterations)
    cpu = time.process_time() - cpu0
    kf = glob.keyframe_poses()
    poses = se2.compose(kf[data["anchor"]], data["rel"])
    stamps = data["stamps"]
    rel = np.loadtxt(relations)
    r = relations_error(stamps, poses, rel[:, 0], rel[:, 1], rel[:, [2, 3, 7]])
    o = relations_error(stamps, data["odom"], rel[:, 0], rel[:, 1], rel[:, [2, 3, 7]])
    groups = []
    for g in loop_groups(rel):
        sel = rel[g]
        e = relations_error(stamps, poses, sel[:, 0], sel[:, 1], sel[:, [2, 3, 7]])
        eo = relations_error(stamps, data["odom"], sel[:, 0], sel[:, 1], sel[:, [2, 3, 7]])
        groups.append({"t2": [round(float(sel[:, 1].min()), 1), round(float(sel[:, 1].max()), 1)], "n": len(g),
                       "trans_mean": round(e["trans_mean"], 4), "rot_mean_deg": round(e["rot_mean_deg"], 3),
                       "odometry_trans_mean": round(eo["trans_mean"], 3)})
    out = {"trans_mean": r["trans_mean"], "rot_mean_deg": r["rot_mean_deg"], "count": r["count"],
           "odometry_trans_mean": o["trans_mean"], "loop_groups": groups, "global_cpu_s": cpu,
           "loop_closures": glob.loop_closures, "wide_clusters": glob.wide_clusters,
           "wide_searches": glob.wide_searches, "clusters": [c[:2] + (c[3],) for c in glob.log]}
    for name in ("place_searches", "place_candidates"):
        if hasattr(glob, name):
            out[name] = getattr(glob, name)
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("record")
    a.add_argument("log", type=Path)
    a.add_argument("cache", type=Path)
    b = sub.add_parser("replay")
    b.add_argument("cache", type=Path)
    b.add_argument("relations", type=Path)
    b.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE", help="loop_closure config changes (JSON values)")
    args = p.parse_args()
    if args.cmd == "record":
        out = record(args.log, args.cache)
    else:
        changes = {k: json.loads(v) for k, v in (s.split("=", 1) for s in args.set)}
        out = replay(args.cache, args.relations, changes)
    print(json.dumps(out, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
