"""Shadow twin benchmark: fault detection, false alarms in nominal walking, and the twin's cost.

Prints ONE JSON object (a progress bar on stderr). Every trial is one sim session (SimRobot with
the lidar, gait, SLAM in step, the shadow twin on the state stream: spider/twin/shadow.py), built
by spider.session.session.build as `spider run --shadow` builds it.

- ``detection``: the suite (each of the 24 servos limp, each leg missing, 6 servos stuck at
  different angles, 4 two-leg losses, a slippery floor (every foot's sliding friction 0.15), an
  unmapped box put in the path) on the built-in worlds' routes. The fault is switched on mid-run
  (``SimRobot.inject_fault`` / ``place_box``) at ``--fault-at`` s; detected = the first alarm within 5 s
  after it (every route walks from t = 1 s, so that is 5 s of walking). Reported: the detected
  fraction (goal >= 95 %), the median and p90 time to the alarm, the kind of each alarm (a box
  should be a collision), and any alarm BEFORE the fault (a false alarm).
- ``false_alarms``: nominal walking for ``--nominal-s`` of sim time in total (goal: 30 min, 0 alarms)
  across the worlds, speeds, strafes, turns, starts and stops, pattern switches, posture changes and
  a leg moved (LegJoints) while standing; each segment is followed by its reverse so the robot stays
  near its spawn. Reported: alarms, and the residual's distribution (p50 / p99 / max of the
  heading, lateral and shortfall residuals over full moving windows): what the thresholds rest on.
- ``cost``: the twin's own thread CPU time per sim second (predictor + residual + alarm), over every
  trial (goal <= 15 % of one core at 50 Hz).

Usage: python scripts/bench_twin.py [--quick] [--workers 2] [--nominal-s 1800] [--fault-at 10]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

WORLDS = (("room", "room_loop"), ("office", "office_loop"), ("loop", "loop_corridor"))
GENERATED = "gen"  # a generated office (spider_sim/worlds/floorplan.py, seed = the trial's): walks east along its corridor
LEGS = ("L1", "L2", "L3", "L4", "R1", "R2", "R3", "R4")
JOINTS = ("coxa", "femur", "tibia")
STUCK = (("L1.femur", 20), ("R2.tibia", -80), ("L3.coxa", 25), ("R4.femur", -10), ("L4.tibia", -40), ("R1.coxa", -25))
TWO_LEGS = (("L2", "L3"), ("R1", "R2"), ("L1", "R4"), ("L4", "R3"))


def fault_suite() -> list[dict]:
    """The faults of the detection suite: name and what to switch on."""
    suite = [{"name": f"{leg}.{j} limp", "faults": [{"servo": f"{leg}.{j}", "kind": "limp"}]} for leg in LEGS for j in JOINTS]
    suite += [{"name": f"{leg} missing", "faults": [{"leg": leg, "kind": "missing"}]} for leg in LEGS]
    suite += [{"name": f"{s} stuck {a}", "faults": [{"servo": s, "kind": "stuck", "at_deg": a}]} for s, a in STUCK]
    suite += [{"name": f"{a}+{b} missing", "faults": [{"leg": a, "kind": "missing"}, {"leg": b, "kind": "missing"}]} for a, b in TWO_LEGS]
    suite += [{"name": "slippery floor", "faults": [{"leg": leg, "kind": "friction", "sliding": 0.15} for leg in LEGS], "expect": "slip"}]
    suite += [{"name": "unmapped box", "box": True, "expect": "collision"}]
    return suite


class _Segments:
    """A nominal script as a command source: (duration [s], command) segments, held in turn."""

    name = "script"

    def __init__(self, segments: list[tuple[float, object]]) -> None:
        self.starts = np.cumsum([0.0] + [d for d, _ in segments])
        self.segments = segments
        self.done = False

    def command(self, t: float):
        i = int(np.searchsorted(self.starts, t, side="right")) - 1
        if i >= len(self.segments):
            self.done = True
            return None
        return self.segments[i][1]


def nominal_segments(seed: int, duration_s: float) -> list[tuple[float, object]]:
    """Random nominal walking: each motion followed by its reverse; stops, patterns, postures, leg moves."""
    from gait.commands import LegJoints, Posture, ServoPower, SetPattern, Stop, Walk

    rng = np.random.default_rng(seed)
    segs: list[tuple[float, object]] = [(0.02, ServoPower(True)), (2.0, Stop())]
    total = 2.0
    while total < duration_s:
        kind = rng.choice(["forward", "strafe", "turn", "arc", "stop", "pattern", "posture", "leg"], p=[.2, .15, .15, .2, .08, .08, .07, .07])
        d = float(rng.uniform(2.0, 6.0))
        if kind in ("forward", "strafe", "turn", "arc"):
            v = float(rng.uniform(0.05, 0.2))
            w = float(rng.uniform(0.15, 0.5)) * rng.choice([-1, 1])
            twist = {"forward": (v, 0, 0), "strafe": (0, v * rng.choice([-1, 1]), 0), "turn": (0, 0, w), "arc": (v, 0, w * 0.5)}[kind]
            segs += [(d, Walk(*twist)), (d, Walk(*(-np.array(twist))))]
            total += 2 * d
        elif kind == "stop":
            segs.append((d, Stop()))
            total += d
        elif kind == "pattern":
            segs += [(0.5, SetPattern(str(rng.choice(["tetrapod", "ripple", "wave"])))), (d, Walk(0.1, 0, 0)), (d, Walk(-0.1, 0, 0))]
            total += 2 * d + 0.5
        elif kind == "posture":
            segs += [(d, Posture(float(rng.uniform(0.08, 0.13)), float(rng.uniform(-0.1, 0.1)), float(rng.uniform(-0.1, 0.1)))),
                     (d, Walk(0.1, 0, 0)), (d, Walk(-0.1, 0, 0)), (1.0, Posture(0.11))]
            total += 3 * d + 1
        else:
            leg = int(rng.integers(8))
            segs += [(1.0, Stop()), (d, LegJoints(leg, (float(rng.uniform(-0.3, 0.3)), float(rng.uniform(0.2, 0.8)), float(rng.uniform(-1.5, -0.8))))),
                     (2.0, Stop())]
            total += d + 3
    return segs


def trial(job: dict) -> dict:
    """One sim session with the shadow twin; the fault (if any) switched on at job["fault_at"]."""
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    from spider.session.options import RunOptions
    from spider.session.session import build

    world_name, route = job["world"], job.get("route")
    world = None
    persons = []
    if world_name == GENERATED:
        from gait.commands import ServoPower, Stop, Walk
        from spider_sim.worlds.floorplan import generated_world

        world = generated_world(name=f"gen_office_{job['seed']}", seed=job["seed"], furniture=0)
        if job.get("nominal"):  # along the corridor and back, at drawn speeds, with stops
            rng = np.random.default_rng(job["seed"])
            segs = [(0.02, ServoPower(True)), (2.0, Stop())]
            while sum(d for d, _ in segs) < job["duration_s"]:
                v, d = float(rng.uniform(0.05, 0.2)), float(rng.uniform(3.0, 8.0))
                segs += [(d, Walk(v, 0.0, 0.0)), (float(rng.uniform(0.5, 3.0)), Stop()), (d, Walk(-v, 0.0, 0.0)), (1.0, Stop())]
            persons = [_Segments(segs)]
        else:
            persons = [_Segments([(0.02, ServoPower(True)), (1.0, Stop()), (job["duration_s"], Walk(0.15, 0.0, 0.0))])]
        route = None
    if job.get("box"):
        from spider_sim.worlds.world import MovableBox, World, load_world

        base = load_world(world_name)
        world = World(name=f"{world_name}_box", yaml_path=base.yaml_path, grid=base.grid, spawn=base.spawn,
                      movable=(MovableBox(0.25, 0.25, 0.4),))
    if job.get("nominal") and world_name != GENERATED:
        persons = [_Segments(nominal_segments(job["seed"], job["duration_s"]))]
        route = None
    opts = RunOptions(backend="sim", world=None if world is not None else world_name, route=route, duration_s=job["duration_s"],
                      seed=job["seed"], out=Path(tempfile.mkdtemp(prefix="bench_twin_")), progress=False, shadow=True)
    session = build(opts, persons=persons, scripted=not persons, world=world)
    t_f = job.get("fault_at")
    if job.get("faults"):
        def switch(loop, faults=job["faults"]):
            for f in faults:
                loop.robot.inject_fault(f)
        session.loop.at(t_f, switch)
    if job.get("box"):
        def drop(loop):
            x, y, yaw = session.robot.true_pose()
            session.robot.place_box(0, x + 0.55 * math.cos(yaw), y + 0.55 * math.sin(yaw), yaw)
        session.loop.at(t_f, drop)
    contacts: list[float] = []  # robot times the robot touched a wall or a box (sim truth): a collision there is no false alarm

    class _Contacts:
        name = "contacts"
        last = 0

        def publish(self, snap):  # noqa: ANN001
            n = len(session.loop.truth.contact_pairs())  # the sim's truth: robot geoms touching walls or boxes now
            if n and not self.last:
                contacts.append(round(float(snap.t), 2))
            self.last = n

        def close(self) -> None:
            pass

    session.stream.attach(_Contacts())
    if job.get("keep_series"):
        session.twin.trace = []
    wall0 = time.perf_counter()
    session.run()
    m = session.twin.metrics()
    out = {"name": job["name"], "world": world_name, "seed": job["seed"], "sim_s": m["sim_s"], "wall_s": round(time.perf_counter() - wall0, 2),
           "cpu_s": m["cpu_s"], "alarms": m["alarms"], "residual": m["residual"], "dropped": m["dropped"], "gaps": m["gaps"],
           "falls": session.loop.record.falls, "contacts": contacts[:200]}
    if t_f is not None:
        before = [a for a in m["alarms"] if a["t_s"] < t_f]
        after = [a for a in m["alarms"] if t_f <= a["t_s"] <= t_f + 5.0 + 1e-6]
        out.update(fault_at=t_f, false_before=len(before), detected=bool(after),
                   delay_s=round(after[0]["t_s"] - t_f, 3) if after else None, kind=after[0]["kind"] if after else None,
                   expect=job.get("expect", "damage"))
    if job.get("keep_series"):
        out["series"] = [(r["t"], r["heading_rad"], r["lateral_m"], r["along_m"], r["moving"]) for r in session.twin.residuals]
        out["trace"] = session.twin.trace
    return out


def jobs_for(args: argparse.Namespace) -> list[dict]:
    suite = fault_suite()
    if args.quick:
        keep = {"L2.femur limp", "R3.tibia limp", "L1.coxa limp", "L3 missing", "R2.tibia stuck -80", "L2+L3 missing",
                "slippery floor", "unmapped box"}
        suite = [s for s in suite if s["name"] in keep]
    worlds = WORLDS + ((GENERATED, None),) if args.generated else WORLDS
    jobs = []
    for i, s in enumerate(suite):
        world, route = worlds[i % len(worlds)]
        if s.get("box"):
            world, route = "room", "room_loop"
        jobs.append({**s, "kind": "fault", "world": world, "route": route, "seed": i, "fault_at": args.fault_at,
                     "duration_s": args.fault_at + 5.5, "keep_series": args.series})
    n_nominal = max(1, int(round(args.nominal_s / args.nominal_run_s)))
    for k in range(n_nominal):
        world = worlds[k % len(worlds)][0]
        jobs.append({"name": f"nominal {world} {k}", "kind": "nominal", "nominal": True, "world": world, "seed": args.nominal_seed0 + k,
                     "duration_s": args.nominal_run_s, "keep_series": args.series})
    return jobs


def after_contact(alarm: dict, contacts: list[float], before_s: float = 1.0, after_s: float = 6.0) -> bool:
    """The alarm came while or just after the robot touched a wall (a real collision, not a false alarm)."""
    return any(c - before_s <= alarm["t_s"] <= c + after_s for c in contacts)


def summarize(results: list[dict]) -> dict:
    faults = [r for r in results if "fault_at" in r]
    nominal = [r for r in results if "fault_at" not in r]
    delays = [r["delay_s"] for r in faults if r["detected"]]
    res = {k: [] for k in ("heading_rad", "lateral_m", "shortfall_m", "translation_m")}
    for r in nominal:
        for k in res:
            if r["residual"][k]["max"] is not None:
                res[k].append((r["residual"][k]["p50"], r["residual"][k]["p99"], r["residual"][k]["max"]))
    sim_s = sum(r["sim_s"] for r in results)
    cpu_s = sum(r["cpu_s"] for r in results)
    return {
        "detection": {
            "trials": len(faults), "detected": sum(r["detected"] for r in faults),
            "detected_fraction": round(sum(r["detected"] for r in faults) / len(faults), 4) if faults else None,
            "median_delay_s": round(float(np.median(delays)), 3) if delays else None,
            "p90_delay_s": round(float(np.percentile(delays, 90)), 3) if delays else None,
            "kind_as_expected": sum(r["kind"] == r["expect"] for r in faults if r["detected"]),
            "false_before_fault": sum(r["false_before"] for r in faults),
            "missed": [r["name"] for r in faults if not r["detected"]],
            "per_fault": {r["name"]: {"world": r["world"], "delay_s": r["delay_s"], "kind": r["kind"], "falls": r["falls"]} for r in faults},
        },
        "false_alarms": {
            "sim_s": round(sum(r["sim_s"] for r in nominal), 1), "alarms": sum(len(r["alarms"]) for r in nominal),
            "false_alarms": sum(not after_contact(a, r.get("contacts", [])) for r in nominal for a in r["alarms"]),
            "runs_with_wall_contact": sum(bool(r.get("contacts")) for r in nominal),
            "alarm_list": [{"run": r["name"], "at_wall_contact": after_contact(a, r.get("contacts", [])), **a}
                           for r in nominal for a in r["alarms"]],
            "residual_max": {k: round(max((v[2] for v in vs), default=float("nan")), 5) for k, vs in res.items()},
            "residual_p99_max": {k: round(max((v[1] for v in vs), default=float("nan")), 5) for k, vs in res.items()},
            "residual_p50_median": {k: round(float(np.median([v[0] for v in vs])), 5) if vs else None for k, vs in res.items()},
        },
        "cost": {"twin_cpu_s": round(cpu_s, 3), "sim_s": round(sim_s, 1),
                 "core_fraction_at_50hz": round(cpu_s / sim_s, 4) if sim_s else None,
                 "dropped": sum(r["dropped"] for r in results), "gaps": sum(r["gaps"] for r in results)},
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="a small subset: 8 faults, 2 min of nominal walking")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--nominal-s", type=float, default=1800.0, help="nominal walking in total [sim s]")
    p.add_argument("--nominal-run-s", type=float, default=120.0, help="length of one nominal run [sim s]")
    p.add_argument("--fault-at", type=float, default=10.0, help="sim time the fault is switched on [s]")
    p.add_argument("--series", action="store_true", help="keep every window's residual in the output (threshold tuning)")
    p.add_argument("--only", choices=["faults", "nominal"], default=None)
    p.add_argument("--nominal-seed0", type=int, default=100,
                   help="the nominal runs' first seed (default 100, what the thresholds were set on; another draws new scripts)")
    p.add_argument("--seeds", default=None, help="only the nominal runs of these seeds (comma separated), e.g. to re-check alarms")
    p.add_argument("--generated", action="store_true", help="generated offices too (walked along the corridor)")
    p.add_argument("--generated-only", action="store_true", help="only the trials in generated offices")
    args = p.parse_args()
    args.generated = args.generated or args.generated_only
    if args.quick:
        args.nominal_s = min(args.nominal_s, 120.0)
        args.nominal_run_s = min(args.nominal_run_s, 60.0)
    jobs = jobs_for(args)
    if args.only:
        jobs = [j for j in jobs if j["kind"] == ("fault" if args.only == "faults" else "nominal")]
    if args.seeds:
        keep = {int(v) for v in args.seeds.split(",")}
        jobs = [j for j in jobs if j["kind"] == "nominal" and j["seed"] in keep]
    if args.generated_only:
        jobs = [j for j in jobs if j["world"] == GENERATED]
    results = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [pool.submit(trial, j) for j in jobs]
        for k, fut in enumerate(as_completed(futures), 1):
            results.append(fut.result())
            bar = "#" * int(30 * k / len(jobs))
            print(f"\rbench_twin [{bar:<30}] {k}/{len(jobs)} {time.perf_counter() - t0:.0f} s", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    out = {"quick": args.quick, "workers": args.workers, "wall_s": round(time.perf_counter() - t0, 1), **summarize(results)}
    if args.series:
        out["trials"] = results
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
