"""What a repertoire run leaves behind besides its archive: the map plot and the summary.

The 8-dimensional map is drawn flat: rows are the left legs' bins (L1..L4 as a base-5 number,
625 rows), columns the right legs' (R1..R4, 625 columns); a filled cell's colour is its elite's
performance, empty cells white.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from spider.adaptation.map_elites import BINS, Archive, bins_of


def map_image(archive: Archive) -> np.ndarray:
    """(625, 625) performance per cell, NaN where empty."""
    side = BINS**4
    img = np.full((side, side), np.nan)
    a = archive.arrays()
    if len(a["cells"]):
        b = bins_of(a["cells"])
        weights = BINS ** np.arange(4)
        img[b[:, :4] @ weights, b[:, 4:] @ weights] = a["performance"]
    return img


def write_map_plot(archive: Archive, path: Path, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = map_image(archive)
    fig, ax = plt.subplots(figsize=(7, 6), dpi=110)
    shown = ax.imshow(img, origin="lower", interpolation="nearest", cmap="viridis")
    fig.colorbar(shown, ax=ax, label="performance: forward speed - turn penalty [m/s]")
    ax.set_xlabel("right legs' contact bins R1..R4 (base 5, R1 least significant)")
    ax.set_ylabel("left legs' contact bins L1..L4 (base 5)")
    ax.set_title(title or f"gait repertoire: {len(archive)} of {BINS ** 8} cells, {archive.evaluations} evaluations")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def write_summary(archive: Archive, numbers: dict[str, Any], path: Path) -> dict[str, Any]:
    """summary.json: cells filled, evaluations, wall and CPU time, per-core rates, the best elite."""
    best = archive.best()
    wall, cpu, workers = float(numbers["wall_s"]), float(numbers["cpu_s"]), int(numbers["workers"])
    out = {
        "cells_filled": len(archive),
        "cells_total": BINS**8,
        "evaluations": archive.evaluations,
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 2),
        "workers": workers,
        "evaluations_per_s": round(archive.evaluations / wall, 3) if wall > 0 else None,
        "evaluations_per_cpu_s": round(archive.evaluations / cpu, 3) if cpu > 0 else None,
        "best_performance_mps": None if best is None else round(best[2], 4),
        "command_vx_mps": numbers.get("command_vx_mps"),
        "trial_duration_s": numbers.get("duration_s"),
    }
    Path(path).write_text(json.dumps(out, indent=2) + "\n")
    return out
