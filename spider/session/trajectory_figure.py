"""The picture of a run (``trajectory.png`` in its outputs): trajectories over the SLAM map, drawn with Pillow.

Pillow is a core dependency, so every run writes it (matplotlib is only in the [scale] extra).
Light: free space SLAM saw; black: cells SLAM found occupied; grey (sim): the world's walls, the
ground truth the map is scored against; then, each narrower over the last, green (sim): the true
trajectory, orange: the gait odometry, blue: SLAM's trajectory after the final optimisation (where
they agree, a blue line with orange and green edges); red circle: the start. The canvas is the world's raster in the sim (the SLAM map resampled into it), else the SLAM
map; the title bar says what is drawn and the run's numbers.
"""

from __future__ import annotations

import numpy as np
from PIL import Image, ImageDraw

from slam.map_io import GridMap

SCALE = 4  # output pixels per map cell (5 cm cells: 80 px a metre)
MAX_SIDE_PX = 4000  # a large map is drawn at fewer pixels per cell, not as a 100-megapixel image
TITLE_PX = 18
COLOURS = {"truth": (60, 190, 80), "odometry": (240, 150, 30), "slam": (30, 90, 220)}


def render(slam_map: GridMap | None, truth_map: GridMap | None, slam_xy: np.ndarray, odom_xy: np.ndarray,
           truth_xy: np.ndarray | None, title: str) -> Image.Image:
    """The figure: ``slam_xy``, ``odom_xy``, ``truth_xy`` (N, 2) [m, world frame] over the maps; None when there is
    no map at all (a run that mapped nothing)."""
    base = truth_map if truth_map is not None else slam_map
    if base is None:
        return None
    res, (ox, oy) = base.resolution, base.origin[:2]
    h, w = base.shape
    img = np.full((h, w, 3), 235, dtype=np.uint8)  # unknown
    vals = _resampled(slam_map, base) if slam_map is not None else np.full((h, w), -1)
    img[(vals >= 0) & (vals <= 25)] = (255, 255, 255)
    if truth_map is not None:
        img[truth_map.occupied()] = (170, 170, 170)
    img[vals >= 65] = (0, 0, 0)
    scale = max(1, min(SCALE, MAX_SIDE_PX // max(h, w, 1)))
    pic = Image.new("RGB", (w * scale, h * scale + TITLE_PX), (255, 255, 255))
    pic.paste(Image.fromarray(img[::-1]).resize((w * scale, h * scale), Image.NEAREST), (0, TITLE_PX))
    draw = ImageDraw.Draw(pic)

    def to_px(p: np.ndarray) -> list[tuple[float, float]]:
        return [((x - ox) / res * scale, TITLE_PX + (h - (y - oy) / res) * scale) for x, y in p]

    paths = (("truth", truth_xy, 11), ("odometry", odom_xy, 5), ("slam", slam_xy, 2))  # each narrower over the last
    for name, xy, width in paths:
        if xy is not None and len(xy) > 1:
            draw.line(to_px(np.asarray(xy)[:, :2]), fill=COLOURS[name], width=max(1, width * scale // SCALE), joint="curve")
    start = next((np.asarray(xy)[:1, :2] for _, xy, _ in paths if xy is not None and len(xy)), None)
    if start is not None:
        (sx, sy), r = to_px(start)[0], 3 * scale
        draw.ellipse([sx - r, sy - r, sx + r, sy + r], outline=(200, 40, 40), width=3)
    draw.text((6, 3), title, fill=(0, 0, 0))
    return pic


def legend(with_truth: bool) -> str:
    """What the colours are, for the title."""
    return "SLAM (blue), odometry (orange)" + (", truth (green, grey walls)" if with_truth else "") + " over the SLAM map"


def _resampled(slam_map: GridMap, base: GridMap) -> np.ndarray:
    """The SLAM map's values (-1 unknown, 0..100) at the centres of ``base``'s cells (nearest cell; -1 outside)."""
    h, w = base.shape
    res, (ox, oy) = base.resolution, base.origin[:2]
    rows, cols = np.mgrid[0:h, 0:w]
    xy = np.stack([ox + (cols.ravel() + 0.5) * res, oy + (rows.ravel() + 0.5) * res], axis=1)
    rc = slam_map.world_to_cell(xy)
    sh, sw = slam_map.shape
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < sh) & (rc[:, 1] >= 0) & (rc[:, 1] < sw)
    vals = np.full(len(xy), -1)
    vals[inside] = slam_map.data[rc[inside, 0], rc[inside, 1]]
    return vals.reshape(h, w)
