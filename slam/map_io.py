"""Occupancy maps in ROS map_server / Nav2 format: YAML + PGM (+ PNG preview), read and write.

``GridMap.data`` follows nav_msgs/OccupancyGrid: int8, -1 unknown, 0..100 occupied percent,
row 0 is the *lowest* y (so ``data[row, col]`` covers x = origin_x + (col + 0.5) * res,
y = origin_y + (row + 0.5) * res). Image files run top row first, so rows flip on I/O.
Writer as Nav2's map_saver (trinary): occupied 0, free 254, unknown 205, thresholds 0.65 / 0.196 (ROS map_saver; with
Nav2's 0.25 the unknown shade 205 would read back as free).
Reader as map_server: p = (255 - pixel) / 255 (negate 0), p > occupied_thresh -> 100,
p < free_thresh -> 0, else unknown (mode trinary, the default); mode scale keeps the shades in
between as 1..99 (99 (p - free_thresh) / (occupied_thresh - free_thresh)); mode raw takes the pixel
value as the cell value (0..100, else unknown). Any image Pillow reads (PGM, PNG, ...) works.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

FREE_PIXEL, OCCUPIED_PIXEL, UNKNOWN_PIXEL = 254, 0, 205


class MapFormatError(ValueError):
    """A map YAML or image is missing or malformed; the message names the file and the key."""


@dataclass
class GridMap:
    """A 2D occupancy grid in the map frame."""

    data: np.ndarray  # (H, W) int8: -1 unknown, 0 free .. 100 occupied; row 0 = lowest y
    resolution: float  # [m / cell]
    origin: tuple[float, float, float]  # pose of the lower-left corner of cell (0, 0): x [m], y [m], yaw [rad]

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape  # type: ignore[return-value]

    def occupied(self) -> np.ndarray:
        """Boolean (H, W) mask of occupied cells (>= 65 %)."""
        return self.data >= 65

    def cell_centers(self, mask: np.ndarray) -> np.ndarray:
        """World (x, y) of the centres of the cells in ``mask`` -> (K, 2) [m]."""
        rows, cols = np.nonzero(mask)
        return np.stack([self.origin[0] + (cols + 0.5) * self.resolution, self.origin[1] + (rows + 0.5) * self.resolution], axis=1)

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """World (x, y) (K, 2) -> integer (row, col) (K, 2); may fall outside the grid."""
        xy = np.asarray(xy, dtype=float)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(int)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(int)
        return np.stack([row, col], axis=-1)


def to_pixels(grid: GridMap) -> np.ndarray:
    """Trinary Nav2 pixels (H, W) uint8, top row first."""
    px = np.full(grid.data.shape, UNKNOWN_PIXEL, dtype=np.uint8)
    px[(grid.data >= 0) & (grid.data <= 25)] = FREE_PIXEL
    px[grid.data >= 65] = OCCUPIED_PIXEL
    return px[::-1]


def write_map(yaml_path: str | Path, grid: GridMap, png: bool = True) -> Path:
    """Write ``NAME.yaml`` + ``NAME.pgm`` (+ ``NAME.png`` preview); returns the YAML path."""
    yaml_path = Path(yaml_path)
    yaml_path.parent.mkdir(parents=True, exist_ok=True)
    pgm_path = yaml_path.with_suffix(".pgm")
    pixels = to_pixels(grid)
    Image.fromarray(pixels, mode="L").save(pgm_path)
    if png:
        Image.fromarray(pixels, mode="L").save(yaml_path.with_suffix(".png"))
    meta = {
        "image": pgm_path.name,
        "mode": "trinary",
        "resolution": float(grid.resolution),
        "origin": [float(v) for v in grid.origin],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,  # 205 (unknown) reads back as unknown, as ROS map_saver writes
    }
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return yaml_path


def read_map_yaml(yaml_path: str | Path) -> dict:
    """The YAML mapping of a map file, validated (clear errors naming the key)."""
    yaml_path = Path(yaml_path)
    if not yaml_path.is_file():
        raise MapFormatError(f"map file not found: {yaml_path}")
    try:
        meta = yaml.safe_load(yaml_path.read_text())
    except yaml.YAMLError as exc:
        raise MapFormatError(f"{yaml_path}: not valid YAML: {exc}") from exc
    if not isinstance(meta, dict):
        raise MapFormatError(f"{yaml_path}: a map YAML must be a mapping with image, resolution, origin")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapFormatError(f"{yaml_path}: missing key '{key}'")
    try:
        res = float(meta["resolution"])
        origin = [float(v) for v in meta["origin"]]
    except (TypeError, ValueError) as exc:
        raise MapFormatError(f"{yaml_path}: resolution must be a number and origin [x, y, yaw]") from exc
    if not (res > 0 and np.isfinite(res)) or len(origin) != 3 or not np.all(np.isfinite(origin)):
        raise MapFormatError(f"{yaml_path}: resolution must be > 0 and origin three finite numbers")
    meta["resolution"], meta["origin"] = res, origin
    return meta


def read_map(yaml_path: str | Path) -> GridMap:
    """Load a map_server YAML + image as a GridMap (row 0 = lowest y)."""
    yaml_path = Path(yaml_path)
    meta = read_map_yaml(yaml_path)
    image_path = (yaml_path.parent / str(meta["image"])).resolve()
    if not image_path.is_file():
        raise MapFormatError(f"{yaml_path}: image '{meta['image']}' not found at {image_path}")
    try:
        pixels = np.asarray(Image.open(image_path).convert("L"), dtype=float)
    except (OSError, SyntaxError, ValueError) as exc:  # Pillow: UnidentifiedImageError (OSError), bad headers
        raise MapFormatError(f"{image_path}: cannot read image: {exc}") from exc
    mode = str(meta.get("mode", "trinary"))
    if mode not in ("trinary", "scale", "raw"):
        raise MapFormatError(f"{yaml_path}: mode '{mode}' unknown; map_server modes: trinary, scale, raw")
    data = np.full(pixels.shape, -1, dtype=np.int8)
    if mode == "raw":
        ok = pixels <= 100
        data[ok] = pixels[ok].astype(np.int8)
        return GridMap(data=data[::-1].copy(), resolution=meta["resolution"], origin=tuple(meta["origin"]))
    p = pixels / 255.0 if int(meta.get("negate", 0)) else (255.0 - pixels) / 255.0
    occ_t, free_t = float(meta.get("occupied_thresh", 0.65)), float(meta.get("free_thresh", 0.196))
    if mode == "scale":
        mid = (p >= free_t) & (p <= occ_t)
        data[mid] = np.clip(np.round(99.0 * (p[mid] - free_t) / (occ_t - free_t)), 1, 99).astype(np.int8)
    data[p > occ_t] = 100
    data[p < free_t] = 0
    return GridMap(data=data[::-1].copy(), resolution=meta["resolution"], origin=tuple(meta["origin"]))
