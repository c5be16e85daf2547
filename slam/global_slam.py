"""Global SLAM: keyframe and submap nodes in a sparse pose graph, loop-closure constraints, optimisation.

As Cartographer (Hess et al. 2016, sec. V) with Konolige's sparse pose adjustment as the solver
(slam/pose_graph.py): nodes are keyframes and submaps; every keyframe gets a constraint to each
submap it was inserted into and one to the previous keyframe (both from local SLAM), and, on every
n-th keyframe, constraints to nearby finished submaps found by LoopClosureSearch (robust edges). The
graph is optimised in step every ``optimize_every_n_nodes`` keyframes, so runs are deterministic.
New nodes enter the global frame through the latest submap's local -> global correction.
Solver: slam/pose_graph.py (SPA, Levenberg-Marquardt with IRLS, scipy SuperLU): no extra compiled
dependency, and at these sizes (6k keyframes, 19k edges on Intel) an optimisation takes ~0.1 s;
loop edges use the Cauchy kernel so a false match fades instead of bending the map.
Submaps are searched for a keyframe in order of least-recently-tried, nearest first, with a window
that grows with the distance travelled since the submap (drift grows with it).
"""

from __future__ import annotations

import math

import numpy as np

import se2
from slam.local_slam import LocalResult
from slam.loop_closure import LoopClosureSearch
from slam.pose_graph import PoseGraph
from slam.preprocess import voxel_filter
from slam.submap import Submap


def _information(sigma_m: float, sigma_rad: float) -> np.ndarray:
    return np.diag([1.0 / sigma_m**2, 1.0 / sigma_m**2, 1.0 / sigma_rad**2])


class GlobalSlam:
    """Pose graph over keyframes and submaps; see the module docstring."""

    def __init__(self, cfg) -> None:  # noqa: ANN001  (LoopClosureConfig)
        self.cfg = cfg
        self.graph = PoseGraph(cfg.robust_kernel, cfg.robust_delta)
        self.search = LoopClosureSearch(cfg.search_depth, cfg.min_score, cfg.cache_submaps)
        self.submaps: dict[int, Submap] = {}
        self.submap_node: dict[int, int] = {}  # submap index -> graph node
        self.submap_travel: dict[int, float] = {}  # travelled distance at the submap's last insertion [m]
        self.node_graph: list[int] = []  # keyframe index -> graph node
        self.node_local: list[np.ndarray] = []  # keyframe local poses (3,)
        self.node_points: list[np.ndarray] = []  # keyframe match points (K, 2) sensor frame
        self.node_travel: list[float] = []
        self.loop_min_travel_m = cfg.loop_min_travel_m
        self.loop_closures = 0  # accepted constraints to submaps at least loop_min_travel_m back
        self.constraints = 0  # all accepted node-to-finished-submap constraints
        self._last_try: dict[int, int] = {}
        self._fin_ids: list[int] = []  # finished submaps, in finishing order
        self._fin_nodes = np.zeros(0, dtype=np.int64)  # their graph nodes
        self._fin_centres = np.zeros((0, 2))  # their centres in their own frames
        self._since_opt = 0
        self._loops_at_opt = 0
        self.info_intra = _information(cfg.intra_sigma_m, cfg.intra_sigma_rad)
        self.info_odom = _information(cfg.odom_sigma_m, cfg.odom_sigma_rad)
        self.info_loop = _information(cfg.loop_sigma_m, cfg.loop_sigma_rad)
        self.optimizations = 0

    def correction(self) -> np.ndarray:
        """Local -> global transform (3,) of the newest submap."""
        if not self.submap_node:
            return np.zeros(3)
        s = max(self.submap_node)
        return se2.compose(self._pose(self.submap_node[s]), se2.inverse(self.submaps[s].local_pose))

    def _pose(self, node: int) -> np.ndarray:
        return self.graph._poses.data[node]  # noqa: SLF001  (read without copying the whole array)

    def add(self, result: LocalResult, match_points: np.ndarray) -> int:
        """Add a keyframe from local SLAM; returns its keyframe index."""
        corr = self.correction()
        if result.new_submap is not None:
            sm = result.new_submap
            self.submaps[sm.index] = sm
            self.submap_node[sm.index] = self.graph.add_node(se2.compose(corr, sm.local_pose))
        k = len(self.node_graph)
        travel = 0.0
        if k:
            d = se2.relative(self.node_local[-1], result.local_pose)
            travel = self.node_travel[-1] + math.hypot(d[0], d[1])
        node = self.graph.add_node(se2.compose(corr, result.local_pose))
        self.node_graph.append(node)
        self.node_local.append(result.local_pose.copy())
        self.node_points.append(match_points)
        self.node_travel.append(travel)
        for s in result.inserted_into:
            sm = self.submaps[s]
            sm.node_ids.append(k)
            self.submap_travel[s] = travel
            self.graph.add_edge(self.submap_node[s], node, se2.relative(sm.local_pose, result.local_pose),
                                self.info_intra, robust=False)
        if k:
            self.graph.add_edge(self.node_graph[k - 1], node, se2.relative(self.node_local[k - 1], result.local_pose),
                                self.info_odom, robust=False)
        if result.finished_submap is not None:
            self._add_finished(result.finished_submap)
        if k % self.cfg.every_n_nodes == 0:
            self._search_constraints(k)
        self._since_opt += 1
        n_opt = self.cfg.optimize_every_n_nodes
        # optimise every n nodes when a loop was closed since the last time (else the chain is already consistent)
        if self._since_opt >= n_opt and (self.loop_closures > self._loops_at_opt or self._since_opt >= 4 * n_opt):
            self.optimize(self.cfg.optimize_iterations)
        return k

    def _add_finished(self, sm: Submap) -> None:
        """Register a finished submap as a loop-closure candidate (arrays for the vectorised distance test)."""
        m = len(self._fin_ids)
        if m == len(self._fin_nodes):
            self._fin_nodes = np.concatenate([self._fin_nodes, np.zeros(max(m, 16), dtype=np.int64)])
            self._fin_centres = np.concatenate([self._fin_centres, np.zeros((max(m, 16), 2))])
        self._fin_ids.append(sm.index)
        self._fin_nodes[m] = self.submap_node[sm.index]
        self._fin_centres[m] = sm.centre

    def _search_constraints(self, k: int) -> None:
        cfg = self.cfg
        node = self.node_graph[k]
        pose = self._pose(node).copy()
        m = len(self._fin_ids)
        if m == 0:
            return
        fin = self._fin_ids
        sp = self.graph._poses.data[self._fin_nodes[:m]]  # noqa: SLF001  (M, 3) current submap poses
        local = self._fin_centres[:m]  # (M, 2) centres in each submap's frame
        c, si = np.cos(sp[:, 2]), np.sin(sp[:, 2])
        cx = sp[:, 0] + c * local[:, 0] - si * local[:, 1]
        cy = sp[:, 1] + si * local[:, 0] + c * local[:, 1]
        dist = np.hypot(cx - pose[0], cy - pose[1])
        near = np.flatnonzero(dist <= cfg.max_distance_m)
        cands = [(self._last_try.get(fin[i], -1), float(dist[i]), fin[i]) for i in near
                 if self.submaps[fin[i]].node_ids[-1] != k]  # not the submap this node just finished
        cands.sort()
        coarse = None
        for _, _, s in cands[: cfg.max_submaps_per_node]:
            self._last_try[s] = k
            sm = self.submaps[s]
            travel = max(self.node_travel[k] - self.submap_travel[s], 0.0)
            lin = min(cfg.base_linear_window_m + cfg.linear_window_per_m * travel, cfg.max_linear_window_m)
            ang = min(cfg.base_angular_window_rad + cfg.angular_window_per_m * travel, cfg.max_angular_window_rad)
            initial = se2.relative(self._pose(self.submap_node[s]), pose)
            far = travel >= self.loop_min_travel_m
            if coarse is None:
                coarse = voxel_filter(self.node_points[k], cfg.search_voxel_m)
            res = self.search.search(sm, self.node_points[k], initial, lin, ang,
                                     cfg.global_min_score if far else cfg.min_score, coarse)
            if res.found:
                self.graph.add_edge(self.submap_node[s], node, res.pose, self.info_loop, robust=True)
                self.constraints += 1
                if far:
                    self.loop_closures += 1

    def optimize(self, iterations: int) -> dict:
        """Optimise the pose graph now."""
        self._since_opt = 0
        self._loops_at_opt = self.loop_closures
        self.optimizations += 1
        return self.graph.optimize(max_iterations=iterations)

    def keyframe_poses(self) -> np.ndarray:
        """Global poses (K, 3) of all keyframes."""
        return self.graph.poses[np.asarray(self.node_graph, dtype=int)] if self.node_graph else np.zeros((0, 3))
