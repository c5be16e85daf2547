"""`spider sweep`: search gait parameters in the twin with Ray Tune (one machine or an existing Ray cluster).

Each trial walks one gait (pattern, cycle time, duty factor, step height, commanded speed) through
spider/GaitTune-v0 with zero residuals and measures speed, cost of transport and stability
(spider_sim/envs/gait_eval.py). Outputs in --out: ``results.csv`` (one row per trial),
``speed_vs_cot.png`` and ``best_gait.yaml`` (the best parameters in the robot description's
``gait:`` format, per pattern under ``patterns:``). Needs the [scale] extra (ray[tune], matplotlib).
"""

from __future__ import annotations

import argparse
import csv
import os
from pathlib import Path
from typing import Any

from spider.errors import ConfigError

HELP = "search gait parameters for speed, cost of transport and stability with Ray Tune"
EXAMPLES = """examples:
  spider sweep --samples 32 --out runs/sweep                  # local Ray, all cores
  spider sweep --patterns tetrapod ripple --speed-mps 0.1 0.3 --samples 64
  spider sweep --address ray://head:10001 --samples 512       # an existing Ray cluster
  spider sweep --samples 8 --update-description models/spider.yaml   # write the best into the YAML
"""
METRICS = {"score": "max", "speed_mps": "max", "cot": "min"}
COLUMNS = [
    "pattern", "cycle_time_s", "duty_factor", "step_height_m", "command_vx_mps", "speed_mps", "speed_error",
    "cot", "mean_power_w", "max_tilt_deg", "min_height_m", "fell", "score", "trial_id",
]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--samples", type=int, default=16, help="number of trials (default 16)")
    p.add_argument("--patterns", nargs="+", default=["tetrapod", "ripple", "wave"], help="patterns to search")
    p.add_argument("--cycle-scale", nargs=2, type=float, default=[0.6, 1.4], metavar=("MIN", "MAX"),
                   help="cycle time as a multiple of the pattern's default (default 0.6 1.4)")
    p.add_argument("--duty-offset", nargs=2, type=float, default=[-0.1, 0.1], metavar=("MIN", "MAX"),
                   help="duty factor offset from the pattern's default (default -0.1 0.1)")
    p.add_argument("--step-height-m", nargs=2, type=float, default=[0.02, 0.06], metavar=("MIN", "MAX"))
    p.add_argument("--speed-mps", nargs=2, type=float, default=[0.1, 0.25], metavar=("MIN", "MAX"),
                   help="commanded forward speed range [m/s]")
    p.add_argument("--duration-s", type=float, default=6.0, help="measured walking time per trial [s]")
    p.add_argument("--warmup-s", type=float, default=1.0, help="start-up time before measuring [s]")
    p.add_argument("--metric", choices=sorted(METRICS), default="score", help="what 'best' means (default score)")
    p.add_argument("--out", type=Path, default=Path("runs/sweep"), help="output directory")
    p.add_argument("--address", default=None, help="Ray cluster to join (e.g. auto, ray://HOST:10001); default: start a local Ray")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (default: all)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0)
    p.add_argument("--seed", type=int, default=0, help="seeds the parameter sampling and the sims")
    p.add_argument("--description", type=Path, default=None, help="robot description YAML (default models/spider.yaml)")
    p.add_argument("--update-description", type=Path, default=None, metavar="YAML",
                   help="also rewrite the gait: section of this description file with the best parameters")


def gait_trial(config: dict[str, Any]) -> dict[str, Any]:
    """One Ray Tune trial: pattern-relative config -> measured gait (a flat dict of numbers)."""
    from gait.phase import pattern
    from spider_sim.envs.gait_eval import evaluate_gait

    p = pattern(config["pattern"])
    duty = min(max(p.duty_factor + config["duty_offset"], 0.3), 0.95)
    desc = config.get("description")
    return evaluate_gait(
        config["pattern"], p.cycle_time_s * config["cycle_scale"], duty, config["step_height_m"],
        command_vx_mps=config["command_vx_mps"], duration_s=config["duration_s"], warmup_s=config["warmup_s"],
        seed=config["seed"], description=desc,
    )


def run_sweep(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Run the trials on Ray; returns one row per trial (COLUMNS)."""
    import ray
    from ray import tune
    from ray.tune.search.basic_variant import BasicVariantGenerator

    from gait.phase import PATTERNS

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
    }
    started = not ray.is_initialized()
    if started:
        if args.address:
            ray.init(address=args.address, log_to_driver=False)
        else:
            ray.init(num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False)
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


def best_row(rows: list[dict[str, Any]], metric: str = "score", pattern: str | None = None) -> dict[str, Any] | None:
    """The best non-fallen trial by ``metric`` (optionally of one pattern)."""
    ok = [r for r in rows if not r["fell"] and (pattern is None or r["pattern"] == pattern)]
    if not ok:
        return None
    sign = 1.0 if METRICS[metric] == "max" else -1.0
    return max(ok, key=lambda r: sign * float(r[metric]))


def gait_yaml(rows: list[dict[str, Any]], metric: str = "score") -> str:
    """The best parameters as the description's ``gait:`` section (per-pattern timing under patterns:)."""
    best = best_row(rows, metric)
    if best is None:
        raise ConfigError("no trial walked without falling: nothing to write")
    lines = [
        "gait:",
        "  # Written by `spider sweep`: the best trial by " + metric + f" (speed {best['speed_mps']:.3f} m/s, CoT {best['cot']:.2f}).",
        f"  pattern: {best['pattern']}",
        f"  cycle_time_s: {best['cycle_time_s']:.3f}",
        f"  duty_factor: {best['duty_factor']:.3f}",
        f"  step_height_m: {best['step_height_m']:.4f}",
    ]
    per = {p: best_row(rows, metric, p) for p in sorted({r["pattern"] for r in rows})}
    per = {p: r for p, r in per.items() if r is not None}
    if per:
        lines.append("  patterns:")
        lines += [f"    {p}: {{cycle_time_s: {r['cycle_time_s']:.3f}, duty_factor: {r['duty_factor']:.3f}}}" for p, r in per.items()]
    return "\n".join(lines) + "\n"


def replace_gait_section(path: Path, section: str) -> None:
    """Rewrite the top-level ``gait:`` block of a description YAML, keeping everything else."""
    from spider.description import load_description

    lines = path.read_text().splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.startswith("gait:"))
    except StopIteration:
        start = len(lines)
    end = start + 1
    while end < len(lines) and (not lines[end].strip() or lines[end][0] in " #"):
        end += 1
    path.write_text("\n".join(lines[:start] + section.rstrip("\n").splitlines() + lines[end:]) + "\n")
    load_description(path)  # must still parse


def write_table(rows: list[dict[str, Any]], path: Path) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def write_plot(rows: list[dict[str, Any]], path: Path, metric: str = "score") -> None:
    """Speed vs cost of transport, one colour per pattern, falls as crosses, the best starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=100)
    for name in sorted({r["pattern"] for r in rows}):
        ok = [r for r in rows if r["pattern"] == name and not r["fell"] and r["cot"] != float("inf")]
        ax.scatter([r["speed_mps"] for r in ok], [r["cot"] for r in ok], label=name, alpha=0.8)
        fell = [r for r in rows if r["pattern"] == name and r["fell"]]
        if fell:
            ax.scatter([r["speed_mps"] for r in fell], [0.0] * len(fell), marker="x", color="gray", label=f"{name} (fell)")
    best = best_row(rows, metric)
    if best is not None:
        ax.scatter([best["speed_mps"]], [best["cot"]], marker="*", s=250, color="gold", edgecolor="k", label=f"best ({metric})", zorder=5)
    ax.set_xlabel("achieved speed [m/s]")
    ax.set_ylabel("cost of transport  sum|tau w| / (m g v)")
    ax.set_title(f"gait sweep: {len(rows)} trials")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    try:
        import matplotlib  # noqa: F401
        import ray  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"spider sweep needs the [scale] extra (ray[tune], matplotlib): pip install 'spider-twin[scale]' ({exc.name} missing)") from exc
    if args.samples < 1:
        raise ConfigError("--samples must be at least 1")
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
    args.out.mkdir(parents=True, exist_ok=True)
    rows = run_sweep(args)
    write_table(rows, args.out / "results.csv")
    write_plot(rows, args.out / "speed_vs_cot.png", args.metric)
    best = best_row(rows, args.metric)
    if best is not None:
        section = gait_yaml(rows, args.metric)
        (args.out / "best_gait.yaml").write_text(section)
        if args.update_description:
            replace_gait_section(args.update_description, section)
        print(section, end="")
    falls = sum(bool(r["fell"]) for r in rows)
    print(f"{len(rows)} trials ({falls} fell) -> {args.out}/results.csv, speed_vs_cot.png" + (", best_gait.yaml" if best else ""))
    return 0
