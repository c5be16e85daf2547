"""`spider adapt`: Intelligent Trial and Error on the robot: find a gait that walks with the damage it has.

A Gaussian process over the repertoire's behaviours (prior mean: the speed each elite walked in
the twin) picks the next gait to try by its upper confidence bound; each trial walks the robot
out and back through the run loop and is measured by SLAM (never ground truth); the GP learns
from it; it stops when a measured gait reaches alpha x the best prediction left, or at the
trial or robot-time budget (spider/adaptation/ite.py). ``--seed-diagnosis "L3 missing"`` (the
shadow twin's label; repeat it for more) makes the fault-aware gait without that leg the first
trial. Outputs in --out: ``adapt.json`` (every trial, the reason it stopped, the choice),
``gait.yaml`` (the chosen ``gait:`` section) and ``description.yaml`` (the robot description with
it merged: ``spider run --description OUT/description.yaml``), one folder per trial.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from spider.errors import ConfigError

HELP = "adapt the gait to damage on the robot: trial and error guided by the gait repertoire, measured by SLAM"
EXAMPLES = """examples:
  spider adapt --backend sim --description damaged.yaml --repertoire runs/repertoire --out runs/adapt
  spider adapt --backend real --repertoire runs/repertoire --budget-s 120 --out runs/adapt
  spider adapt --backend udp://spider.local:9870 --seed-diagnosis "L3 missing" --out runs/adapt
  spider run --description runs/adapt/description.yaml            # walk with the adapted gait
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", default="sim", help="sim, real or udp://HOST:PORT (default sim)")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--repertoire", type=Path, default=None,
                   help="a `spider repertoire` output folder (its archive.npz; default runs/repertoire if it is there, "
                        "else the repertoire shipped in data/repertoire)")
    p.add_argument("--budget-s", type=float, default=120.0, help="robot time the trials may take [s] (default 120)")
    p.add_argument("--max-trials", type=int, default=15, help="most trials (default 15)")
    p.add_argument("--alpha", type=float, default=0.9, help="stop when measured >= alpha x best prediction (default 0.9)")
    p.add_argument("--speed-mps", type=float, default=0.2, help="commanded forward speed of the trials (default 0.2)")
    p.add_argument("--walk-s", type=float, default=4.0, help="each trial walks this long out, and back [s] (default 4)")
    p.add_argument("--seed-diagnosis", action="append", default=[], metavar="LABEL",
                   help='a diagnosis label such as "L3 missing" (repeatable): try the fault-aware gait without that leg first')
    p.add_argument("--description", type=Path, default=None, help="robot description YAML (sim, real; default models/spider.yaml)")
    p.add_argument("--world", default=None, help="sim world (default room)")
    p.add_argument("--seed", type=int, default=0, help="sim seed")
    p.add_argument("--key", default=None, help="link key file (udp backend)")


def run(args: argparse.Namespace) -> int:
    from spider.adaptation.candidates import fault_aware, from_archive
    from spider.adaptation.ite import Adaptation
    from spider.adaptation.map_elites import load_archive
    from spider.adaptation.specs import drag_notes, dragging_of, lost_legs_of
    from spider.paths import DEFAULT_DESCRIPTION
    from spider.robot.description import load_description
    from spider.session.adapt_trial import run_adaptation
    from spider.session.options import RunOptions

    if not args.budget_s > 0 or args.max_trials < 1 or not 0 < args.alpha <= 1 or not args.walk_s > 1 or not args.speed_mps > 0:
        raise ConfigError("--budget-s and --speed-mps must be > 0, --walk-s > 1, --max-trials >= 1 and --alpha in (0, 1]")
    lost = lost_legs_of(args.seed_diagnosis)
    if args.repertoire is None:
        from spider.paths import default_repertoire

        args.repertoire = default_repertoire()
    archive_path = args.repertoire / "archive.npz"
    if not archive_path.is_file():
        raise ConfigError(f"--repertoire {args.repertoire}: no archive.npz there (build one with `spider repertoire --out DIR`)")
    try:
        archive, _ = load_archive(archive_path)
    except ValueError as exc:
        raise ConfigError(f"--repertoire: {exc}") from None
    candidates = from_archive(archive)
    if not candidates:
        raise ConfigError(f"--repertoire {args.repertoire}: no elite walked forward in the twin; nothing to adapt from")
    base_path = args.description if args.description is not None else DEFAULT_DESCRIPTION
    desc = load_description(args.description)
    first = None
    dragging = dragging_of(args.seed_diagnosis)
    for note in drag_notes(dragging):  # said before any trial: the gait trails the leg and trims against its drag
        print(f"spider adapt: {note}; walking without it, its coxa trailing", file=sys.stderr)
    if lost:
        candidates.append(fault_aware(desc, lost, prior=max(c.prior for c in candidates), dragging=dragging))
        first = len(candidates) - 1
    opts = RunOptions(backend=args.backend, world=args.world, seed=args.seed, key=args.key, description=args.description)
    adaptation = Adaptation(candidates, alpha=args.alpha, max_trials=args.max_trials, budget_s=args.budget_s, first=first)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    run_adaptation(adaptation, opts, args.out, speed_mps=args.speed_mps, walk_s=args.walk_s,
                   echo=lambda line: print(line, file=sys.stderr))
    interrupted = adaptation.reason == "interrupted"
    best = adaptation.best
    summary = write_outputs(adaptation, desc, base_path, args, time.perf_counter() - t0, notes=drag_notes(dragging))
    if best is None:
        print("no trial finished", file=sys.stderr)
        return 130 if interrupted else 1
    print(f"{summary['trials']} trials, {summary['robot_s']:.0f} s of robot time ({adaptation.reason}); chosen: "
          f"{summary['chosen']['label']} at {best.performance:.3f} m/s -> {args.out}/description.yaml")
    return 130 if interrupted else 0


def write_outputs(adaptation, desc, base_path: Path, args: argparse.Namespace, wall_s: float, notes: list[str] = ()) -> dict:
    """adapt.json, and for the best trial gait.yaml and description.yaml (the base description with it merged)."""
    from gait.params import merge_gait_settings
    from spider.session.sweep_report import gait_section, replace_gait_section

    best = adaptation.best
    trials = [{"label": adaptation.candidates[t.index].label, "predicted_mps": round(adaptation.candidates[t.index].prior, 4),
               "performance_mps": round(t.performance, 4), "speed_mps": round(t.speed_mps, 4), "turn_rad": round(t.turn_rad, 4),
               "robot_s": round(t.robot_s, 2), "drift_deg_per_m": round(t.drift_deg_per_m, 3),
               "heading_trim": round(t.heading_trim, 4)} for t in adaptation.trials]
    summary = {
        "backend": args.backend, "repertoire": str(args.repertoire), "candidates": len(adaptation.candidates),
        "trials": len(adaptation.trials), "robot_s": round(adaptation.robot_s, 2), "wall_s": round(wall_s, 2),
        "stopped": adaptation.reason, "notes": list(notes), "history": trials,
        "chosen": None if best is None else {**trials[adaptation.trials.index(best)], "gait": adaptation.best_gait},
    }
    (args.out / "adapt.json").write_text(json.dumps(summary, indent=2) + "\n")
    if best is not None:
        c = adaptation.candidates[best.index]
        section = gait_section(merge_gait_settings(desc.gait_defaults, adaptation.best_gait),
                               f"`spider adapt`: {c.label}, {best.performance:.3f} m/s measured by SLAM")
        (args.out / "gait.yaml").write_text(section)
        shutil.copyfile(base_path, args.out / "description.yaml")
        replace_gait_section(args.out / "description.yaml", section)
    return summary
