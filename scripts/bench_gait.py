"""Benchmark the gait in the twin: per pattern, top speed, speed and yaw-rate errors, cost of transport, torque, odometry drift.

Prints one JSON object to stdout (progress to stderr). Room world, lidar off, seed 0.
    .venv/bin/python scripts/bench_gait.py [--patterns tetrapod,ripple,wave] [--hold-s 20]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gait import commands as cmd  # noqa: E402
from se2 import wrap  # noqa: E402
from spider.runtime.drive import DT  # noqa: E402
from spider_eval.trace import make_sim, run  # noqa: E402

SPEEDS_MPS = (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
SETTLE_S = 2.0  # start-up transient left out of the averages [s]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _walk(name: str, twist: tuple[float, float, float], hold_s: float) -> dict:
    """Walk one command for hold_s; ground-truth speeds in the start frame, power, torque, odometry error."""
    robot, engine = make_sim()
    engine.step(cmd.SetPattern(name), DT)
    trace = run(robot, engine, cmd.Walk(*twist), hold_s)
    a = trace.arrays()
    k = int(round(SETTLE_S / DT))
    p, t = a["pose"], a["t"]
    x0, y0, th0 = p[0]
    c, s = np.cos(th0), np.sin(th0)

    def local(i: int) -> np.ndarray:  # ground truth in the start frame
        d = p[i, :2] - (x0, y0)
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], wrap(p[i, 2] - th0)])

    span = t[-1] - t[k]
    v = (local(-1)[:2] - local(k)[:2]) / span
    w = float(np.sum(wrap(np.diff(p[k:, 2])))) / span
    truth = local(-1)
    odom = a["odom"][-1]
    path_m = float(np.sum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1)))
    mass = robot.description.total_mass_kg
    speed = float(np.hypot(*v))
    return {
        "fell": trace.fell(),
        "v": v,
        "w": w,
        "cot": float(np.mean(a["power_w"][k:]) / (mass * 9.81 * speed)) if speed > 1e-3 else None,
        "peak_torque_frac": float(a["torque"].max() / robot.description.servo.stall_torque_nm),
        "odometry_drift": float(np.linalg.norm(odom[:2] - truth[:2]) / path_m) if path_m > 0.05 else None,
        "odometry_sigma_m": float(np.sqrt(np.trace(engine.odometry()[1][:2, :2]))),
        "odometry_error_m": float(np.linalg.norm(odom[:2] - truth[:2])),
        "limits": _limits(engine),
    }


def _limits(engine) -> tuple[float, float]:
    """The engine's speed cap [m/s] and in-place yaw-rate cap [rad/s] for its current pattern."""
    from gait.limits import limit_twist

    xy, d, T, p = engine.neutral[:, :2], engine.duty, engine.cycle_time_s, engine.params
    return float(limit_twist(np.array([10.0, 0, 0]), xy, d, T, p)[0]), float(limit_twist(np.array([0, 0, 10.0]), xy, d, T, p)[2])


def bench_pattern(name: str, hold_s: float) -> dict:
    """All the numbers for one pattern."""
    t0 = time.time()
    base = _walk(name, (0.1, 0.0, 0.0), hold_s)
    _log(f"{name}: 0.1 m/s -> {base['v'][0]:.3f} m/s, fell={base['fell']}")
    best, peak = (float(base["v"][0]), 0.1) if not base["fell"] else (0.0, 0.0), base["peak_torque_frac"]
    for speed in SPEEDS_MPS[1:]:
        r = _walk(name, (speed, 0.0, 0.0), hold_s)
        _log(f"{name}: {speed} m/s -> {r['v'][0]:.3f} m/s, fell={r['fell']}, peak torque {r['peak_torque_frac']:.2f}")
        if r["fell"]:
            break
        peak = max(peak, r["peak_torque_frac"])
        if r["v"][0] > best[0]:
            best = (float(r["v"][0]), speed)
        if r["v"][0] < 0.8 * speed:  # the engine's limits cap it: faster commands change nothing
            break
    turn = _walk(name, (0.0, 0.0, 0.5), min(hold_s, 10.0))
    _log(f"{name}: 0.5 rad/s -> {turn['w']:.3f} rad/s, fell={turn['fell']}  ({time.time() - t0:.0f} s)")
    return {
        "max_speed_mps": round(best[0], 4),
        "max_speed_command_mps": best[1],
        "speed_error": round(abs(base["v"][0] - 0.1) / 0.1, 4),
        "yaw_rate_error": round(abs(turn["w"] - 0.5) / 0.5, 4),
        "cot": round(base["cot"], 3) if base["cot"] is not None else None,
        "peak_torque_frac": round(max(peak, turn["peak_torque_frac"]), 3),
        "odometry_drift": round(base["odometry_drift"], 4) if base["odometry_drift"] is not None else None,
        "fell_at_0_1_mps": base["fell"],
        "odometry_error_m": round(base["odometry_error_m"], 4),  # end-point error after the 0.1 m/s walk
        "odometry_sigma_m": round(base["odometry_sigma_m"], 4),  # what the odometry covariance claims
        "speed_limit_mps": round(base["limits"][0], 4),  # engine cap for this pattern (servo speed, reach)
        "yaw_rate_limit_rad_s": round(base["limits"][1], 4),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--patterns", default="tetrapod,ripple,wave", help="comma-separated pattern names")
    ap.add_argument("--hold-s", type=float, default=20.0, help="duration of each walk [s] (the issue asks 20)")
    args = ap.parse_args()
    out = {name: bench_pattern(name, args.hold_s) for name in args.patterns.split(",")}
    out["config"] = {"world": "room", "seed": 0, "hold_s": args.hold_s, "dt_s": DT, "speeds_mps": list(SPEEDS_MPS)}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
