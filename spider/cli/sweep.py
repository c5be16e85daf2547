"""`spider sweep`: search gait parameters in the twin with Ray Tune (one machine or an existing Ray cluster).

Each trial walks one gait (pattern, cycle time, duty factor, step height, commanded speed) through
spider/GaitTune-v0 with zero residuals and measures speed, cost of transport and stability
(spider_sim/envs/gait_eval.py). Outputs in --out: ``results.csv`` (one row per trial),
``speed_vs_cot.png`` and ``best_gait.yaml`` (the best parameters in the robot description's
``gait:`` format, per pattern under ``patterns:``). Needs the [scale] extra (ray[tune], matplotlib).
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
from typing import Any

from spider.cli.inputs import OUTPUT_DIR
from spider.errors import ConfigError
from spider.session.sweep_report import COLUMNS, METRICS

HELP = "search gait parameters for speed, cost of transport and stability with Ray Tune"
EXAMPLES = """examples:
  spider sweep --samples 32 --out runs/sweep                  # local Ray, all cores
  spider sweep --patterns tetrapod ripple --speed-mps 0.1 0.3 --samples 64
  spider sweep --address ray://head:10001 --samples 512       # an existing Ray cluster
  spider sweep --samples 8 --update-description models/spider.yaml   # write the best into the YAML
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--samples", type=int, default=16, help="number of trials (default 16)")
    p.add_argument("--patterns", nargs="+", default=["tetrapod", "ripple", "wave"], help="patterns to search")
    p.add_argument("--cycle-scale", nargs=2, type=float, default=[0.6, 1.4], metavar=("MIN", "MAX"),
                   help="cycle time as a multiple of the pattern's in the description (default 0.6 1.4)")
    p.add_argument("--duty-offset", nargs=2, type=float, default=[-0.1, 0.1], metavar=("MIN", "MAX"),
                   help="duty factor offset from the pattern's in the description (default -0.1 0.1)")
    p.add_argument("--step-height-m", nargs=2, type=float, default=[0.02, 0.06], metavar=("MIN", "MAX"),
                   help="step height range [m] (default 0.02 0.06)")
    p.add_argument("--speed-mps", nargs=2, type=float, default=[0.1, 0.25], metavar=("MIN", "MAX"),
                   help="commanded forward speed range [m/s] (default 0.1 0.25)")
    p.add_argument("--duration-s", type=float, default=6.0, help="measured walking time per trial [s]")
    p.add_argument("--warmup-s", type=float, default=1.0, help="start-up time before measuring [s]")
    p.add_argument("--metric", choices=sorted(METRICS), default="score", help="what 'best' means (default score)")
    p.add_argument("--out", type=OUTPUT_DIR, default=Path("runs/sweep"), help="output directory")
    p.add_argument("--address", default=None, help="Ray cluster to join (e.g. auto, ray://HOST:10001); default: start a local Ray")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="Ray CPUs per trial (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seeds the parameter sampling and the sims")
    p.add_argument("--description", type=Path, default=None, help="robot description YAML (default models/spider.yaml)")
    p.add_argument("--update-description", type=Path, default=None, metavar="YAML",
                   help="also rewrite the gait: section of this description file with the best parameters")


def base_timing(desc) -> dict[str, list[float]]:
    """Each pattern's (cycle_time_s, duty_factor) in the description: what the sweep's ranges are relative to."""
    from gait.phase import PATTERNS

    params = desc.gait_params()
    return {name: list(params.cycle(name)) for name in PATTERNS}


def gait_trial(config: dict[str, Any]) -> dict[str, Any]:
    """One Ray Tune trial: pattern-relative config -> measured gait (a flat dict of numbers)."""
    from spider.session.backends import evaluate_gait_in_sim as evaluate_gait

    cycle_s, duty = config["base_timing"][config["pattern"]]
    duty = min(max(duty + config["duty_offset"], 0.3), 0.95)
    desc = config.get("description")
    return evaluate_gait(
        config["pattern"], cycle_s * config["cycle_scale"], duty, config["step_height_m"],
        command_vx_mps=config["command_vx_mps"], duration_s=config["duration_s"], warmup_s=config["warmup_s"],
        seed=config["seed"], description=desc,
    )


def run_sweep(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Run the trials on Ray; returns one row per trial (COLUMNS)."""
    import ray
    from ray import tune
    from ray.tune.search.basic_variant import BasicVariantGenerator

    from gait.phase import PATTERNS
    from spider.robot.description import load_description

    unknown = sorted(set(args.patterns) - set(PATTERNS))
    if unknown:
        raise ConfigError(f"unknown pattern(s) {', '.join(unknown)}; choose from: {', '.join(PATTERNS)}")
    space = {
        "pattern": tune.choice(list(args.patterns)),
        "cycle_scale": tune.uniform(*args.cycle_scale),
        "duty_offset": tune.uniform(*args.duty_offset),
        "step_height_m": tune.uniform(*args.step_height_m),
        "command_vx_mps": tune.uniform(*args.speed_mps),
        "duration_s": args.duration_s,
        "warmup_s": args.warmup_s,
        "seed": args.seed,
        "description": str(args.description.resolve()) if args.description else None,
        "base_timing": base_timing(load_description(args.description)),
    }
    started = init_ray(args.address, args.num_cpus)
    try:
        tuner = tune.Tuner(
            tune.with_resources(gait_trial, {"cpu": args.cpus_per_trial}),
            param_space=space,
            tune_config=tune.TuneConfig(
                num_samples=args.samples, metric=args.metric, mode=METRICS[args.metric],
                search_alg=BasicVariantGenerator(random_state=args.seed),
            ),
            run_config=tune.RunConfig(name="gait_sweep", storage_path=str((args.out / "ray").resolve()), verbose=0),
        )
        grid = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    rows = []
    for result in grid:
        if result.error is not None or not result.metrics or "score" not in result.metrics:
            continue
        rows.append({key: result.metrics.get(key) for key in COLUMNS[:-1]} | {"trial_id": result.metrics.get("trial_id")})
    if not rows:
        raise ConfigError("every sweep trial failed; see the Ray logs in " + str(args.out / "ray"))
    return rows


def on_loopback(address: str | None) -> bool:
    """True for no address (a local Ray) or a Ray address on this machine's loopback."""
    if not address:
        return True
    host = address.split("://", 1)[-1].rsplit(":", 1)[0].strip("[]")
    return host in ("localhost", "::1") or host.startswith("127.")


RANGES = {"--cycle-scale": "cycle_scale", "--duty-offset": "duty_offset", "--step-height-m": "step_height_m",
          "--speed-mps": "speed_mps"}
POSITIVE_RANGES = ("--cycle-scale", "--step-height-m", "--speed-mps")  # a gait needs a cycle, a step and a speed


def validate(args: argparse.Namespace) -> None:
    """Every number checked before Ray starts: a negative trial length would 'measure' NaN speeds, and a
    reversed range is Ray's traceback."""
    if args.samples < 1:
        raise ConfigError(f"--samples must be >= 1, got {args.samples}")
    if not args.duration_s > 0:
        raise ConfigError(f"--duration-s must be > 0 s (walking time measured per trial), got {args.duration_s:g}")
    if not args.warmup_s >= 0:
        raise ConfigError(f"--warmup-s must be >= 0 s, got {args.warmup_s:g}")
    if args.num_cpus is not None and args.num_cpus < 1:
        raise ConfigError(f"--num-cpus must be >= 1, got {args.num_cpus}")
    if not args.cpus_per_trial > 0:
        raise ConfigError(f"--cpus-per-trial must be > 0, got {args.cpus_per_trial:g}")
    for flag, name in RANGES.items():
        low, high = getattr(args, name)
        if not (math.isfinite(low) and math.isfinite(high)):
            raise ConfigError(f"{flag} MIN MAX: both must be finite numbers, got {low:g} {high:g}")
        if low > high:
            raise ConfigError(f"{flag} MIN MAX: MIN {low:g} is above MAX {high:g}")
        if flag in POSITIVE_RANGES and not low > 0:
            raise ConfigError(f"{flag} MIN MAX: both must be > 0, got {low:g} {high:g}")


def run(args: argparse.Namespace) -> int:
    validate(args)
    if on_loopback(args.address):  # one machine: Ray on loopback (it would bind and dial the outward IP)
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import matplotlib  # noqa: F401
        import ray  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"spider sweep needs the [scale] extra (ray[tune], matplotlib): pip install 'spider-twin[scale]' ({exc.name} missing)") from exc
    from spider.robot.description import load_description
    from spider.session.sweep_report import best_gait, best_row, gait_section, replace_gait_section, write_plot, write_table

    base = load_description(args.update_description or args.description).gait_defaults
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = run_sweep(args)
    write_table(rows, args.out / "results.csv")
    write_plot(rows, args.out / "speed_vs_cot.png", args.metric)
    best = best_row(rows, args.metric)
    if best is not None:
        note = f"`spider sweep` ({len(rows)} trials): best by {args.metric}, {best['speed_mps']:.3f} m/s, CoT {best['cot']:.2f}"
        section = gait_section(best_gait(rows, args.metric, base), note)
        (args.out / "best_gait.yaml").write_text(section)
        if args.update_description:
            replace_gait_section(args.update_description, section)
        print(section, end="")
    falls = sum(bool(r["fell"]) for r in rows)
    print(f"{len(rows)} trials ({falls} fell) -> {args.out}/results.csv, speed_vs_cot.png" + (", best_gait.yaml" if best else ""))
    return 0


def init_ray(address: str | None, num_cpus: int | None) -> bool:
    """Join the Ray cluster at ``address`` or start a local one (no dashboard); True if this call started it.

    Shared by `spider sweep` and `spider eval`; a caller that started Ray shuts it down again."""
    import ray

    if ray.is_initialized():
        return False
    if address:
        ray.init(address=address, log_to_driver=False)
    else:
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    return True
