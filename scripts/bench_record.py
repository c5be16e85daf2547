"""Benchmark of the recorders (--record run.mcap / run.msgpack): cost per loop tick, file size, read-back time.

    .venv/bin/python scripts/bench_record.py [--world office] [--duration 20]

A sim walk (lidar on) is turned into the loop's Snapshots first (not timed); then each recorder
gets every snapshot through ``publish`` and is closed (timed: wall and CPU), and ``spider slam``'s
reader loads the file back (timed). The map rides along as the world's raster, new every 8 scans
(the MCAP recorder writes at most one per 5 s of robot time). Prints ONE JSON object; progress on
stderr. Wall-clock numbers on a shared machine are noisy: ``cpu_us_per_tick`` is the steadier one.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from spider.session.outputs import json_text

MAP_EVERY_SCANS = 8


def snapshots(world: str, duration_s: float, seed: int) -> tuple[list, object, np.ndarray]:
    """Snapshots of a walk in the sim, as the loop publishes them (SLAM pose = odometry: the recorder does not care)."""
    from gait.commands import Walk
    from gait.engine import GaitEngine
    import se2
    from spider.runtime.stream import ScanEvent, Snapshot, Truth
    from spider_sim.robot import SimRobot

    robot = SimRobot(world=world, seed=seed)
    d = robot.description
    gait = GaitEngine(d.geometry(), d.gait_params())
    spawn = np.asarray(robot.world.spawn, dtype=float)
    robot.command_joints(gait.q)
    robot.set_servo_power(True)
    dt, out, scans = 0.02, [], 0
    command = Walk(vx=0.08, wz=0.1)
    t0 = robot.now()
    for k in tqdm(range(int(round(duration_s / dt))), desc="sim", unit="tick", file=sys.stderr, mininterval=0.5):
        q = gait.step(command, dt)
        robot.command_joints(q)
        robot.sleep_until(t0 + (k + 1) * dt)
        odom = se2.compose(spawn, gait.odometry()[0])
        events = tuple(ScanEvent(scan=s, odom=odom, odom_cov=1e-4 * np.eye(3), truth=np.asarray(robot.true_pose(), float)) for s in robot.scans())
        scans += len(events)
        position, quat = robot.true_pose_3d()
        out.append(Snapshot(t=robot.now(), tick=k, command=command, source="bench", q=q, phases=gait.phases.copy(), powered=True,
                            pose=odom, odom=odom, scans=events, scan_seq=scans, slam_pose=odom if scans else None,
                            slam_stamp=events[-1].scan.stamp if events else (out[-1].slam_stamp if out else None),
                            slam_seq=scans, map=robot.world.grid if scans else None, map_seq=scans // MAP_EVERY_SCANS,
                            truth=Truth(pose=np.asarray(robot.true_pose(), float), position=np.asarray(position), quat_wxyz=np.asarray(quat))))
    robot.close()
    return out, robot, spawn


def time_recorder(path: Path, snaps: list, robot: object, spawn: np.ndarray) -> dict:
    from spider.observers.mcap_recorder import open_recorder

    rec = open_recorder(path, description=robot.description, world=robot.world.name, spawn=spawn, seed=0)  # type: ignore[attr-defined]
    rec.publish(snaps[0])  # first-use costs (the MCAP recorder builds its CDR serialisers) are not per tick
    w0, c0 = time.perf_counter(), time.process_time()
    for snap in snaps[1:]:
        rec.publish(snap)
    rec.close()
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    from slam import mcap_log, spider_log

    r0 = time.perf_counter()
    _, scans = (mcap_log if path.suffix == ".mcap" else spider_log).load_log(path)
    read = time.perf_counter() - r0
    sim_s = snaps[-1].t - snaps[0].t
    return {"wall_us_per_tick": 1e6 * wall / (len(snaps) - 1), "cpu_us_per_tick": 1e6 * cpu / (len(snaps) - 1),
            "file_bytes": path.stat().st_size, "bytes_per_sim_s": path.stat().st_size / sim_s,
            "read_s": read, "read_ms_per_scan": 1e3 * read / max(len(scans), 1), "scans_read": len(scans)}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--world", default="office")
    p.add_argument("--duration", type=float, default=20.0, help="sim seconds [s]")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    snaps, robot, spawn = snapshots(args.world, args.duration, args.seed)
    result = {"world": args.world, "sim_s": args.duration, "ticks": len(snaps), "scans": snaps[-1].scan_seq}
    with tempfile.TemporaryDirectory() as tmp:
        for suffix in ("mcap", "msgpack"):
            print(f"bench_record: {suffix} ...", file=sys.stderr)
            result[suffix] = time_recorder(Path(tmp) / f"run.{suffix}", snaps, robot, spawn)
    print(json_text(result, indent=None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
