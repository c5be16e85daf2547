"""2D lidar SLAM: correlative scan matching, submaps, loop closure, pose-graph optimisation, maps.

Flat public API. The engine (engine.py) connects: preprocess.py (range gate, de-skew, voxels) ->
local_slam.py (correlative_matcher.py branch-and-bound + refine.py ICP against submap.py grids)
-> global_slam.py (loop_closure.py, pose_graph.py) -> occupancy_map.py.
"""

from slam.config import FrontEndConfig, LoopClosureConfig, PreprocessConfig, SlamConfig, SubmapConfig
from slam.correlative_matcher import MatchResult
from slam.engine import ScanResult, SlamEngine
from slam.local_slam import LocalResult
from slam.map_io import GridMap, read_map, write_map
from slam.occupancy_map import occupancy_map
from slam.pose_graph import PoseGraph

__all__ = [
    "FrontEndConfig", "GridMap", "LocalResult", "LoopClosureConfig", "MatchResult", "PoseGraph",
    "PreprocessConfig", "ScanResult", "SlamConfig", "SlamEngine", "SubmapConfig", "occupancy_map",
    "read_map", "write_map",
]
