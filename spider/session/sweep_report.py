"""What a gait sweep leaves behind: the results table, the speed-vs-CoT plot, the best gait section.

Rows are flat dicts, one per trial (``COLUMNS``). The best gait is written in the robot
description's ``gait:`` format (what ``gait.gait_params_from`` reads), merged into a base section
(the description's own), so keys the sweep does not search (speed limits, other patterns) stay.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

from spider.errors import ConfigError

METRICS = {"score": "max", "speed_mps": "max", "cot": "min"}  # metric -> which way is better
COLUMNS = [
    "pattern", "cycle_time_s", "duty_factor", "step_height_m", "command_vx_mps", "speed_mps", "speed_error",
    "cot", "mean_power_w", "max_tilt_deg", "min_height_m", "fell", "score", "trial_id",
]


def best_row(rows: list[dict[str, Any]], metric: str = "score", pattern: str | None = None) -> dict[str, Any] | None:
    """The best trial that did not fall, by ``metric`` (optionally of one pattern); None if there is none."""
    ok = [r for r in rows if not r["fell"] and (pattern is None or r["pattern"] == pattern)]
    if not ok:
        return None
    sign = 1.0 if METRICS[metric] == "max" else -1.0
    return max(ok, key=lambda r: sign * float(r[metric]))


def best_gait(rows: list[dict[str, Any]], metric: str = "score", base: dict[str, Any] | None = None) -> dict[str, Any]:
    """``base`` (a ``gait:`` mapping) updated with the best trial, and each pattern's best timing under patterns:."""
    best = best_row(rows, metric)
    if best is None:
        raise ConfigError("no trial walked without falling: there is no best gait to write")
    gait = dict(base or {})
    gait.update(pattern=best["pattern"], cycle_time_s=round(float(best["cycle_time_s"]), 3),
                duty_factor=round(float(best["duty_factor"]), 3), step_height_m=round(float(best["step_height_m"]), 4))
    patterns = {name: dict(v) for name, v in dict(gait.get("patterns") or {}).items()}
    for name in sorted({r["pattern"] for r in rows}):
        r = best_row(rows, metric, name)
        if r is not None:
            patterns[name] = {"cycle_time_s": round(float(r["cycle_time_s"]), 3), "duty_factor": round(float(r["duty_factor"]), 3)}
    gait["patterns"] = patterns
    return gait


def gait_section(gait: dict[str, Any], comment: str = "") -> str:
    """A ``gait:`` mapping as YAML text in the description's layout (patterns as flow mappings)."""
    lines = ["gait:"] + ([f"  # {comment}"] if comment else [])
    for key, value in gait.items():
        if isinstance(value, dict):
            lines.append(f"  {key}:")
            for name, entry in value.items():
                inner = ", ".join(f"{k}: {v}" for k, v in entry.items()) if isinstance(entry, dict) else entry
                lines.append(f"    {name}: {{{inner}}}" if isinstance(entry, dict) else f"    {name}: {inner}")
        else:
            lines.append(f"  {key}: {value}")
    return "\n".join(lines) + "\n"


def replace_gait_section(path: Path, section: str) -> None:
    """Rewrite the top-level ``gait:`` block of a description YAML in place, keeping everything else."""
    from spider.robot.description import load_description

    lines = Path(path).read_text().splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith("gait:")), len(lines))
    end = start + 1
    while end < len(lines) and (not lines[end].strip() or lines[end].startswith(" ")):
        end += 1
    while end > start + 1 and not lines[end - 1].strip():  # keep the blank lines before the next section
        end -= 1
    Path(path).write_text("\n".join(lines[:start] + section.rstrip("\n").splitlines() + lines[end:]) + "\n")
    load_description(path)  # must still parse


def write_table(rows: list[dict[str, Any]], path: Path) -> None:
    """One CSV row per trial, ``COLUMNS`` in order."""
    with Path(path).open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def write_plot(rows: list[dict[str, Any]], path: Path, metric: str = "score") -> None:
    """Speed vs cost of transport, one colour per pattern, falls as crosses on the x axis, the best starred."""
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
