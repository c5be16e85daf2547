"""Benchmark the diagnosis (issue 22): is the true single fault ranked first, and how long does a diagnosis take.

Usage: ``python scripts/bench_diagnosis.py [--window-s 5] [--workers 2] [--limit N] [--only 'L3 missing,nominal']``
Prints ONE JSON object on stdout (a progress bar on stderr).

The suite: each of the 24 servos limp, each of the 8 legs missing, 6 servos stuck (one of each
joint kind on each side), a slippery floor (every foot at sliding 0.25; the hypotheses use 0.2), an
unmapped box walked into (0.4 x 0.8 m; the hypotheses use a 1 m slab), and 3 nominal walks ('nominal'
should win). Each window (spider_sim/diagnosis_walk.py): the twin walks nominally for 3-4 s (the
gait phase differs from case to case), the fault is switched on (``inject_fault``; the box put
down 10 cm beyond the body's reach), and the next ``--window-s`` are diagnosed: the joint targets
sent, the TRUE body poses plus white estimator noise (3 mm per axis, 0.3 deg) as est_poses, the
start state the twin's own at the window start (the fault has not acted yet: the state of a nominal
twin run in parallel on the same targets). Commands cycle through forward 0.1 m/s, forward 0.15 m/s
turning 0.2 rad/s, and a diagonal 0.05/0.05 m/s; the spawn heading differs per case.

Observable: each fault case is also walked without its fault (same seed, command and lead: the
physics is deterministic), and the fault's own effect is the drift of the faulty TRUE motion against
that nominal one over the window (``effect``: translation [m] and heading [rad], spider/twin/residual.py's
least-squares drift). A drift fitted through the window's estimates carries the estimator's noise:
its standard deviation is the per-tick noise times sqrt(12 / ticks), 0.66 mm and 0.07 deg here. A
fault whose effect is under three of those in both moves the robot as a sound one does, within what
the estimates can show: no motion can name it. Such cases are listed (``unobservable``) and left out
of ``top1`` / ``top3``, which are also given over every case (``top1_all`` / ``top3_all``).

Reported: top1 / top3 (fraction of the observable fault cases whose true label is first / in the first three),
the rank and probability of each case, the nominal cases' result, and per diagnosis the wall and
CPU time (median, max) with the number of hypotheses; the machine's load average beside them (the
2 cores are shared: CPU seconds / workers is the wall time an idle machine would give). Each window
carries the twin lidar's scans of its span and the floor's map, so the diagnosis' scan term is in
(``--no-scans``: the motion alone).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

STUCK = ["L1.femur", "L2.tibia", "L3.coxa", "R1.tibia", "R2.femur", "R4.coxa"]


def suite(legs: list[str], joints: tuple[str, ...]) -> list[str]:
    out = [f"{leg}.{joint} limp" for leg in legs for joint in joints]
    out += [f"{leg} missing" for leg in legs]
    out += [f"{servo} stuck" for servo in STUCK]
    out += ["all feet slip", "obstacle front"]
    return out


def observable(effect: dict, ticks: int, sigmas: float = 3.0) -> bool:
    """The fault's drift over the window exceeds ``sigmas`` of the estimator noise's drift in translation or heading."""
    from spider_sim.diagnosis_walk import EST_NOISE_M, EST_NOISE_RAD

    scale = (12.0 / max(ticks, 3)) ** 0.5  # a least-squares slope x span through white noise
    return effect["translation_m"] >= sigmas * EST_NOISE_M * scale or abs(effect["heading_rad"]) >= sigmas * EST_NOISE_RAD * scale


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window-s", type=float, default=5.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="only the first N fault cases (a quick look)")
    ap.add_argument("--only", default=None, help="only these cases, comma-separated labels ('L3 missing,nominal')")
    ap.add_argument("--no-scans", action="store_true", help="score the motion alone (no scan term)")
    args = ap.parse_args()

    from tqdm import tqdm

    from gait.commands import Walk
    from spider.robot.description import JOINT_NAMES, load_description
    from spider.twin.window import TwinWindow
    from spider_sim.diagnosis import COARSE_S, FINE_KEEP, diagnose, hypotheses, relative_motion
    from spider_sim.diagnosis_walk import EST_NOISE_M, EST_NOISE_RAD, walk_window
    from spider.twin.residual import window_residual

    desc = load_description()
    commands = [Walk(vx=0.1), Walk(vx=0.15, wz=0.2), Walk(vx=0.05, vy=0.05)]
    faults = suite(list(desc.leg_names), JOINT_NAMES)[: args.limit]
    cases = faults + ["nominal"] * 3
    if args.only:
        wanted = [c.strip() for c in args.only.split(",")]
        unknown = [c for c in wanted if c not in cases]
        if unknown:
            ap.error(f"--only: unknown case '{unknown[0]}'")
        cases = wanted
    load_start = os.getloadavg()
    rows = []
    for k, truth in enumerate(tqdm(cases, desc="diagnosis", unit="case", file=sys.stderr)):
        cmd = commands[k % len(commands)]
        walked = walk_window(desc, truth, command=cmd, lead_s=3.0 + 0.37 * (k % 3), window_s=args.window_s, seed=k)
        sound = walk_window(desc, "nominal", command=cmd, lead_s=3.0 + 0.37 * (k % 3), window_s=args.window_s, seed=k, lidar=False)
        effect = window_residual(walked.fields["t"], sound.true_poses, walked.true_poses)  # the fault's own effect on the motion
        window = TwinWindow(**walked.fields)
        n_hyp = len(hypotheses(desc, window))
        wall, cpu = time.perf_counter(), time.process_time()
        ranked = diagnose(desc, window, workers=args.workers, scans=not args.no_scans)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        labels = [label for label, _ in ranked]
        rank = labels.index(truth) + 1
        moved = relative_motion(walked.true_poses)[-1]
        rows.append({"truth": truth, "command": [cmd.vx, cmd.vy, cmd.wz], "rank": rank, "p_true": round(ranked[rank - 1][1], 4),
                     "top3": [[label, round(p, 4)] for label, p in ranked[:3]], "hypotheses": n_hyp,
                     "wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "moved_m": round(float((moved[0] ** 2 + moved[1] ** 2) ** 0.5), 3),
                     "turned_deg": round(float(abs(moved[2])) * 57.29578, 2), "wall_ticks": walked.wall_ticks, "scans": len(window.scans),
                     "effect": {"translation_m": round(effect["translation_m"], 5), "heading_rad": round(effect["heading_rad"], 5)},
                     "observable": truth == "nominal" or observable(effect, len(walked.fields["t"]))})
    every_fault = [r for r in rows if r["truth"] != "nominal"]
    fault_rows = [r for r in every_fault if r["observable"]]
    nominal_rows = [r for r in rows if r["truth"] == "nominal"]
    walls = [r["wall_s"] for r in rows]
    cpus = [r["cpu_s"] for r in rows]
    out = {
        "cases": len(fault_rows), "cases_all": len(every_fault),
        "unobservable": [{"truth": r["truth"], "command": r["command"], "effect": r["effect"], "rank": r["rank"]}
                         for r in every_fault if not r["observable"]],
        "top1_all": round(sum(r["rank"] == 1 for r in every_fault) / max(1, len(every_fault)), 4),
        "top3_all": round(sum(r["rank"] <= 3 for r in every_fault) / max(1, len(every_fault)), 4),
        "top1": round(sum(r["rank"] == 1 for r in fault_rows) / max(1, len(fault_rows)), 4),
        "top3": round(sum(r["rank"] <= 3 for r in fault_rows) / max(1, len(fault_rows)), 4),
        "nominal_first": sum(r["rank"] == 1 for r in nominal_rows), "nominal_cases": len(nominal_rows),
        "misranked": [{"truth": r["truth"], "rank": r["rank"], "top3": r["top3"], "observable": r["observable"]}
                      for r in every_fault if r["rank"] > 1],
        "hypotheses": max(r["hypotheses"] for r in rows), "window_s": args.window_s, "workers": args.workers,
        "scan_term": not args.no_scans, "coarse_s": COARSE_S, "fine_keep": FINE_KEEP,
        "wall_s": {"median": round(statistics.median(walls), 3), "max": round(max(walls), 3)},
        "cpu_s": {"median": round(statistics.median(cpus), 3), "max": round(max(cpus), 3)},
        "est_noise": {"m": EST_NOISE_M, "deg": round(EST_NOISE_RAD * 57.29578, 3)},
        "load_average": {"start": [round(v, 2) for v in load_start], "end": [round(v, 2) for v in os.getloadavg()]},
        "cores": os.cpu_count(),
        "rows": rows,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
