"""The exploration figure: each rule's final SLAM map, the path walked, its goals and what it missed (PNG).

Reads the .npz files that ``spider_eval.nav_scenarios.explore_scenario(save=...)`` writes; matplotlib
(the [scale] extra, as ``spider eval``'s plot) draws one panel per run plus coverage against time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from nav.coverage import mapped_free_cells


def missed_cells(z) -> np.ndarray:
    """World points (K, 2) of the world's free cells the final map does not know (the score's rule,
    nav.coverage: free, or a wall drawn one cell thicker)."""
    xy, known = mapped_free_cells(z["truth_map"], float(z["truth_res"]), z["truth_origin"], z["map"], float(z["map_res"]),
                                  z["map_origin"], wall_tolerance_cells=1)
    return xy[~known]


def exploration_figure(runs: list[tuple[str, dict]], out: str | Path) -> Path:
    """``runs``: (npz path, the scenario's result dict) per rule; writes ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(runs)
    fig, axes = plt.subplots(1, n + 1, figsize=(6.5 * n + 5, 5.2), gridspec_kw={"width_ratios": [1.6] * n + [1]})
    for ax, (path, res) in zip(axes[:n], runs):
        z = np.load(path)
        d = z["map"].astype(float)
        img = np.where(d < 0, 0.6, 1.0 - np.clip(d, 0, 100) / 100.0)
        h, w = d.shape
        x0, y0 = z["map_origin"]
        r = float(z["map_res"])
        ax.imshow(img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=(x0, x0 + w * r, y0, y0 + h * r))
        miss = missed_cells(z)
        if len(miss):
            ax.scatter(miss[:, 0], miss[:, 1], s=0.3, c="tab:red", label=f"free, not mapped ({len(miss) * float(z['truth_res']) ** 2:.1f} m$^2$)")
        p = z["path"]
        ax.plot(p[:, 0], p[:, 1], "-", c="tab:blue", lw=0.8, label=f"walked {res.get('walked_m', 0):.0f} m")
        g, st = z["goals"], z["goal_status"]
        ok = st == "succeeded"
        ax.scatter(g[ok, 0], g[ok, 1], s=12, c="tab:green", marker="o", label="goal reached")
        ax.scatter(g[~ok, 0], g[~ok, 1], s=12, c="tab:orange", marker="x", label="goal given up / superseded")
        ax.plot(p[0, 0], p[0, 1], "k*", ms=10)
        t95 = res.get("time_to_95_s")
        ax.set_title(f"{res['rule']}: {100 * res['coverage_at_limit']:.1f} % at {res['limit_s']:.0f} s, "
                     f"95 % at {'-' if t95 is None else f'{t95:.0f} s'}\nended by itself: {res['ended_by_itself']}, "
                     f"home: {res['returned_home']}, collisions {res['collisions']}", fontsize=9)
        ax.set_aspect("equal")
        ax.legend(loc="lower right", fontsize=7, markerscale=3)
    ax = axes[n]
    for _, res in runs:
        cvt = np.asarray(res.get("coverage_vs_time") or [[0, 0]], dtype=float)
        ax.plot(cvt[:, 0], 100 * cvt[:, 1], label=res["rule"])
    ax.axhline(95, c="k", ls=":", lw=0.8)
    ax.axvline(600, c="k", ls=":", lw=0.8)
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("reachable free area mapped [%]")
    ax.set_ylim(0, 100)
    ax.legend()
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
