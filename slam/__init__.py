"""2D lidar SLAM: correlative scan matching, submaps, loop closure, pose-graph optimisation, maps."""

from slam.config import FrontEndConfig, LoopClosureConfig, PreprocessConfig, SlamConfig, SubmapConfig
from slam.engine import ScanResult, SlamEngine
from slam.local_slam import LocalResult
from slam import se2
from slam.map_io import GridMap, read_map, write_map
from slam.occupancy_map import occupancy_map

__all__ = [
    "FrontEndConfig", "GridMap", "LocalResult", "LoopClosureConfig", "PreprocessConfig", "ScanResult",
    "SlamConfig", "SlamEngine", "SubmapConfig", "occupancy_map", "read_map", "write_map",
]
