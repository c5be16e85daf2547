"""`spider repertoire`: a gait repertoire for the robot (or a damaged one) by MAP-Elites in the twin, on Ray.

Outputs in --out: ``archive.npz`` (the elites: cells, genomes, descriptors, performance; also the
checkpoint --resume continues from), ``map.png`` (the filled map), ``summary.json`` (cells filled,
evaluations, wall and CPU time) and ``best_gait.yaml`` (the best elite as a ``gait:`` section).
Needs the [scale] extra (ray, matplotlib).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from spider.errors import ConfigError

HELP = "build a gait repertoire (MAP-Elites over per-leg gait parameters) in the twin, on Ray"
EXAMPLES = """examples:
  spider repertoire --out runs/repertoire --evaluations 20000          # local Ray, all cores
  spider repertoire --out runs/repertoire --evaluations 40000 --resume # continue from the checkpoint
  spider repertoire --out runs/rep_l3 --faults '[{leg: L3, kind: missing}]'
  spider repertoire --out runs/repertoire --address ray://head:10001  # an existing Ray cluster
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, required=True, help="output directory (archive.npz, map.png, summary.json)")
    p.add_argument("--evaluations", type=int, default=20000, help="total evaluations, counting a resumed checkpoint's (default 20000)")
    p.add_argument("--initial", type=int, default=50, help="random genomes before variation starts (default 50)")
    p.add_argument("--checkpoint-every", type=int, default=500, help="write archive.npz every N evaluations (default 500)")
    p.add_argument("--resume", action="store_true", help="continue from --out/archive.npz")
    p.add_argument("--faults", default=None, metavar="SPEC",
                   help="a damaged robot: a fault list as in the description's faults: (YAML/JSON file or inline)")
    p.add_argument("--speed-mps", type=float, default=0.2, help="commanded forward speed of every trial (default 0.2)")
    p.add_argument("--duration-s", type=float, default=3.0, help="measured walking time per trial [s] (default 3)")
    p.add_argument("--warmup-s", type=float, default=1.0, help="walking before measuring [s] (default 1)")
    p.add_argument("--address", default=None, help="Ray cluster to join (e.g. auto, ray://HOST:10001); default: a local Ray")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--seed", type=int, default=0, help="seeds the search")
    p.add_argument("--description", type=Path, default=None, help="robot description YAML (default models/spider.yaml)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from spider.cli.sweep import init_ray, on_loopback

    if on_loopback(args.address):
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import matplotlib  # noqa: F401
        import ray
    except ImportError as exc:
        raise ConfigError("spider repertoire needs the [scale] extra (ray, matplotlib): "
                          f"pip install 'spider-twin[scale]' ({exc.name} missing)") from exc
    if args.evaluations < 1:
        raise ConfigError(f"--evaluations must be at least 1, got {args.evaluations}")
    if args.checkpoint_every < 1:
        raise ConfigError(f"--checkpoint-every must be at least 1, got {args.checkpoint_every}")
    if not (args.speed_mps > 0 and args.duration_s > 0 and args.warmup_s >= 0):
        raise ConfigError("--speed-mps and --duration-s must be > 0 and --warmup-s >= 0")
    from gait.repertoire_params import decode
    from spider.adaptation.specs import faults_from_spec
    from spider.robot.description import load_description
    from spider.session.repertoire import ARCHIVE, RepertoireConfig, run_repertoire
    from spider.session.repertoire_report import write_map_plot, write_summary
    from spider.session.sweep_report import gait_section

    desc = load_description(args.description)
    faults = [f.to_dict() for f in faults_from_spec(args.faults, desc)]
    if args.resume and not (args.out / ARCHIVE).is_file():
        raise ConfigError(f"--resume: no checkpoint {args.out / ARCHIVE}")
    cfg = RepertoireConfig(evaluations=args.evaluations, initial=args.initial, checkpoint_every=args.checkpoint_every,
                           command_vx_mps=args.speed_mps, duration_s=args.duration_s, warmup_s=args.warmup_s, seed=args.seed,
                           description=str(args.description.resolve()) if args.description else None, faults=faults)
    args.out.mkdir(parents=True, exist_ok=True)
    try:
        started = init_ray(args.address, args.num_cpus)
    except Exception as exc:  # noqa: BLE001 - Ray raises plain Exceptions (a node that timed out starting, an unreachable address)
        raise ConfigError(f"could not {'join Ray at ' + args.address if args.address else 'start a local Ray'}: "
                          f"{' '.join(str(exc).split())[:300]}") from None
    try:
        archive, numbers = run_repertoire(cfg, args.out, resume=args.resume, progress=not args.no_progress)
    finally:
        if started:
            ray.shutdown()
    write_map_plot(archive, args.out / "map.png")
    summary = write_summary(archive, numbers, args.out / "summary.json")
    best = archive.best()
    if best is not None:
        note = f"`spider repertoire`: best of {archive.evaluations} evaluations, performance {best[2]:.3f} m/s"
        (args.out / "best_gait.yaml").write_text(gait_section(decode(best[1]), note))
    print(f"{summary['cells_filled']} cells filled of {summary['cells_total']} in {summary['evaluations']} evaluations, "
          f"{summary['wall_s']:.0f} s wall ({summary['evaluations_per_cpu_s']} evaluations per CPU-second) -> {args.out}")
    return 0
