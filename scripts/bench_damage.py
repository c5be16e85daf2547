"""Benchmark adaptation to damage: every leg loss adapted on the twin by `spider adapt`'s loop, then judged on ground truth.

For each case (16 single-leg losses: each leg missing, each leg limp (its femur servo limp); 28
two-leg losses (both missing); the 2 three-leg losses of one side), the damaged twin is adapted
exactly as `spider adapt --backend sim` does it (spider/adaptation/ite.py over the repertoire,
each trial through the run loop, measured by SLAM), seeded with the case's own label as the shadow
twin's diagnosis would name it (``--no-seed``: blind). The chosen gait is then walked by this
benchmark for ``--hold-s`` on the damaged twin and measured on ground truth, which the adaptation
never saw: forward speed along the start heading against the intact robot's at the same command,
heading drift per metre, falls. Targets (issue 23): single and two-leg losses >= 85 % of the
intact speed, <= 2 deg/m, no fall; three legs of one side: no fall, >= 40 %; adaptation <= 120 s
of robot time and <= 15 trials. ``--quick``: three cases. Prints one JSON object (progress on stderr).

    .venv/bin/python scripts/bench_damage.py --repertoire runs/repertoire [--quick] [--out runs/bench_damage]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from spider.adaptation.candidates import fault_aware, from_archive  # noqa: E402
from spider.adaptation.ite import Adaptation  # noqa: E402
from spider.adaptation.map_elites import load_archive  # noqa: E402
from spider.adaptation.specs import drag_notes, dragging_of, lost_legs_of  # noqa: E402
from spider.paths import DEFAULT_DESCRIPTION  # noqa: E402
from spider.robot.description import LEG_NAMES, load_description  # noqa: E402
from spider.session.adapt_trial import run_adaptation  # noqa: E402
from spider.session.options import RunOptions  # noqa: E402
from spider_sim.envs.gait_eval import evaluate_gait_settings  # noqa: E402

SINGLE = [("missing", leg) for leg in LEG_NAMES] + [("limp", leg) for leg in LEG_NAMES]
PAIRS = list(itertools.combinations(LEG_NAMES, 2))
THREE = [("L1", "L2", "L3"), ("R1", "R2", "R3")]
QUICK = [("missing", ("L3",)), ("missing", ("L2", "L3")), ("missing", ("L1", "L2", "L3"))]


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def cases(quick: bool, only: list[str] | None = None) -> list[tuple[str, tuple[str, ...]]]:
    if only:
        picked = []
        for name in only:
            legs, _, kind = name.partition(" ")
            picked.append((kind or "missing", tuple(legs.split("+"))))
        return picked
    if quick:
        return QUICK
    return [(k, (leg,)) for k, leg in SINGLE] + [("missing", p) for p in PAIRS] + [("missing", t) for t in THREE]


def faults_of(kind: str, legs: tuple[str, ...]) -> list[dict]:
    return [{"leg": leg, "kind": "missing"} if kind == "missing" else {"servo": f"{leg}.femur", "kind": "limp"} for leg in legs]


def labels_of(kind: str, legs: tuple[str, ...]) -> list[str]:
    return [f"{leg} missing" if kind == "missing" else f"{leg}.femur limp" for leg in legs]


def damaged_description(faults: list[dict], folder: Path) -> Path:
    path = folder / "damaged.yaml"
    text = Path(DEFAULT_DESCRIPTION).read_text().rstrip("\n") + "\n\nfaults:\n"
    for f in faults:
        text += "  - {" + ", ".join(f"{k}: {v}" for k, v in f.items()) + "}\n"
    path.write_text(text)
    return path


def judge(gait: dict, desc, hold_s: float, speed: float) -> dict:
    r = evaluate_gait_settings(gait, description=desc, command_vx_mps=speed, duration_s=hold_s, warmup_s=1.0)
    return {"speed_mps": round(r["speed_mps"], 4), "drift_deg_per_m": round(r["drift_deg_per_m"], 2), "fell": r["fell"]}


_BASE: dict[Path, list] = {}  # the repertoire's candidates, loaded once per process


def adapt_case(job: tuple) -> dict:
    """Adapt one damage case exactly as `spider adapt` does, then judge the chosen gait on ground truth."""
    kind, legs, args, root, intact_mps = job
    if args.repertoire not in _BASE:
        _BASE[args.repertoire] = from_archive(load_archive(args.repertoire / "archive.npz")[0])
    base = _BASE[args.repertoire]
    name = "+".join(legs) + f" {kind}"
    folder = root / name.replace(" ", "_").replace("+", "")
    folder.mkdir(parents=True, exist_ok=True)
    path = damaged_description(faults_of(kind, legs), folder)
    desc = load_description(path)
    candidates = list(base)
    first = None
    labels = labels_of(kind, legs)
    if not args.no_seed:
        candidates.append(fault_aware(desc, lost_legs_of(labels), prior=max(c.prior for c in base), dragging=dragging_of(labels)))
        first = len(candidates) - 1
    adaptation = Adaptation(candidates, budget_s=args.budget_s, first=first)
    opts = RunOptions(backend="sim", description=path)
    t0 = time.perf_counter()
    run_adaptation(adaptation, opts, folder, speed_mps=args.speed, walk_s=args.walk_s, echo=lambda line: _log(f"{name}: {line}"))
    best = adaptation.best
    chosen = candidates[best.index]
    before = judge({}, desc, args.hold_s, args.speed)
    after = judge(adaptation.best_gait, desc, args.hold_s, args.speed)
    ratio = after["speed_mps"] / intact_mps
    three = len(legs) == 3
    straight = abs(after["drift_deg_per_m"]) <= 2.0
    ok = not after["fell"] and (ratio >= 0.4 if three else ratio >= 0.85 and straight)
    row = {"case": name, "trials": len(adaptation.trials), "robot_s": round(adaptation.robot_s, 1),
           "stopped": adaptation.reason, "notes": [] if args.no_seed else drag_notes(dragging_of(labels)),
           "chosen": chosen.label, "heading_trim": round(best.heading_trim, 4),
           "measured_by_slam_mps": round(best.performance, 4), "measured_drift_deg_per_m": round(best.drift_deg_per_m, 2),
           "intact_gait_on_damage": before, "adapted": after, "speed_ratio": round(ratio, 3), "meets_target": bool(ok),
           "wall_s": round(time.perf_counter() - t0, 1)}
    _log(json.dumps(row))
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repertoire", type=Path, required=True, help="a `spider repertoire` folder (archive.npz, summary.json)")
    ap.add_argument("--quick", action="store_true", help="three cases: L3, L2+L3, L1+L2+L3 missing")
    ap.add_argument("--cases", nargs="+", default=None, metavar="CASE", help='only these cases, e.g. "R1 limp" "L2+L3"')
    ap.add_argument("--no-seed", action="store_true", help="adapt blind (no diagnosis seed)")
    ap.add_argument("--hold-s", type=float, default=10.0, help="ground-truth walk of the chosen gait [s]")
    ap.add_argument("--speed", type=float, default=0.2, help="commanded forward speed [m/s]")
    ap.add_argument("--budget-s", type=float, default=120.0, help="robot time per adaptation [s]")
    ap.add_argument("--walk-s", type=float, default=4.0, help="each trial's walk out (and back) [s]")
    ap.add_argument("--workers", type=int, default=1, help="cases adapted in parallel processes")
    ap.add_argument("--out", type=Path, default=None, help="keep the trials here (default: a temporary folder)")
    args = ap.parse_args()
    t_start = time.perf_counter()
    archive, extra = load_archive(args.repertoire / "archive.npz")
    wall, cpu = float(extra.get("wall_s", np.nan)), float(extra.get("cpu_s", np.nan))
    repertoire = {"cells_filled": len(archive), "evaluations": archive.evaluations, "wall_s": round(wall, 1),
                  "cpu_s": round(cpu, 1), "workers": int(extra.get("workers", 0)),
                  "evaluations_per_cpu_s": round(archive.evaluations / cpu, 3) if cpu > 0 else None}
    intact = judge({}, load_description(), args.hold_s, args.speed)
    _log(f"intact: {intact}")
    root = args.out or Path(tempfile.mkdtemp(prefix="bench_damage_"))
    jobs = [(kind, legs, args, root, intact["speed_mps"]) for kind, legs in cases(args.quick, args.cases)]
    if args.workers > 1:  # each case is its own damaged twin: independent processes, results in case order
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            rows = list(pool.map(adapt_case, jobs))
    else:
        rows = [adapt_case(job) for job in jobs]
    robot_s = [r["robot_s"] for r in rows]
    trials = [r["trials"] for r in rows]
    out = {
        "quick": args.quick, "seeded_by_diagnosis": not args.no_seed, "command_vx_mps": args.speed, "hold_s": args.hold_s,
        "intact": intact, "cases": rows,
        "met": sum(r["meets_target"] for r in rows), "of": len(rows),
        "adaptation_robot_s": {"median": float(np.median(robot_s)), "worst": float(np.max(robot_s))},
        "adaptation_trials": {"median": float(np.median(trials)), "worst": int(np.max(trials))},
        "repertoire": repertoire,
        "wall_s": round(time.perf_counter() - t_start, 1),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
