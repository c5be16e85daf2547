"""The interim main job: spawn the spider in a world, power on, stand up, hold, print what it measured.

    .venv/bin/python -m spider_sim.stand_demo [--world office] [--hold-s 5] [--seed 0] [--json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from spider.description import neutral_joints
from spider_sim.robot import SimRobot

LOOP_DT_S = 0.02  # the 50 Hz control loop


def stand_and_hold(robot: SimRobot, settle_s: float = 2.0, hold_s: float = 5.0) -> dict:
    """Run the stand-up job on ``robot`` and return its measurements (SI units)."""
    desc = robot.description
    q0 = neutral_joints(desc)
    robot.set_servo_power(True)  # the loop powers on first
    heights, peak, contacts, n_scans, n_returns = [], 0.0, [], 0, 0
    wall0 = time.perf_counter()
    t, end = robot.now(), robot.now() + settle_s + hold_s
    while t < end - 1e-9:
        robot.command_joints(q0)
        for scan in robot.scans():
            n_scans += 1
            n_returns += int(np.isfinite(scan.ranges).sum())
        t += LOOP_DT_S
        robot.sleep_until(t)
        if t > settle_s:
            heights.append(robot.body_height())
            peak = max(peak, float(np.abs(robot.actuator_torques()).max()))
            contacts.append(int(robot.foot_contacts().sum()))
    wall = time.perf_counter() - wall0
    h = np.array(heights)
    x, y, yaw = robot.true_pose()
    roll, pitch, _ = robot.body_rpy()
    spawn = robot.ids.spawn
    return {
        "world": getattr(robot.world, "name", "flat"),
        "sim_time_s": round(robot.now(), 6),
        "nominal_height_m": desc.stance_body_height_m,
        "height_mean_m": float(h.mean()),
        "height_max_error_m": float(np.abs(h - desc.stance_body_height_m).max()),
        "peak_torque_nm": peak,
        "peak_torque_of_stall": peak / desc.servo.stall_torque_nm,
        "feet_on_ground_min": int(min(contacts)),
        "roll_deg": float(np.rad2deg(roll)),
        "pitch_deg": float(np.rad2deg(pitch)),
        "drift_m": float(np.hypot(x - spawn[0], y - spawn[1])),
        "yaw_drift_deg": float(np.rad2deg(np.angle(np.exp(1j * (yaw - spawn[2]))))),
        "pose": [x, y, yaw],
        "scans": n_scans,
        "returns_per_scan": n_returns / n_scans if n_scans else 0.0,
        "servo_clamp_events": robot.servo.clamp_events,
        "rtf": (settle_s + hold_s) / wall,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Spawn the spider, stand up, hold, print what it measured.")
    parser.add_argument("--world", default="office", help="built-in world name or map YAML path (default: office)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--settle-s", type=float, default=2.0, help="settling time before measuring [s]")
    parser.add_argument("--hold-s", type=float, default=5.0, help="measured holding time [s]")
    parser.add_argument("--no-lidar", action="store_true", help="run without the sweeping lidar")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of lines")
    args = parser.parse_args(argv)
    robot = SimRobot(world=args.world, seed=args.seed, lidar=not args.no_lidar)
    try:
        result = stand_and_hold(robot, args.settle_s, args.hold_s)
    finally:
        robot.close()
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"world {result['world']}: stood {args.hold_s:g} s after {args.settle_s:g} s settling ({result['rtf']:.1f}x real time)")
    print(f"  body height {result['height_mean_m'] * 1000:.1f} mm (nominal {result['nominal_height_m'] * 1000:.0f} mm, "
          f"max error {result['height_max_error_m'] * 1000:.1f} mm), roll {result['roll_deg']:.2f} deg, pitch {result['pitch_deg']:.2f} deg")
    print(f"  peak servo torque {result['peak_torque_nm']:.3f} N m = {100 * result['peak_torque_of_stall']:.0f}% of stall; "
          f"feet on the ground >= {result['feet_on_ground_min']}/8")
    print(f"  drift {result['drift_m'] * 1000:.1f} mm, yaw {result['yaw_drift_deg']:.2f} deg; "
          f"lidar {result['scans']} scans, {result['returns_per_scan']:.0f} returns per scan")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
