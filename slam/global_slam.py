"""Global SLAM: keyframe and submap nodes in a sparse pose graph, loop-closure constraints, optimisation.

As Cartographer (Hess et al. 2016, sec. V) with Konolige's sparse pose adjustment as the solver
(slam/pose_graph.py): nodes are keyframes and submaps; every keyframe gets a constraint to each
submap it was inserted into and one to the previous keyframe (both from local SLAM), and, on every
n-th keyframe, constraints to nearby finished submaps found by LoopClosureSearch (robust edges). The
graph is optimised in step every ``optimize_every_n_nodes`` keyframes, so runs are deterministic.
New nodes enter the global frame through the latest submap's local -> global correction.
Solver: slam/pose_graph.py (SPA, Levenberg-Marquardt with IRLS, scipy SuperLU): no extra compiled
dependency, and at these sizes (6k keyframes, 19k edges on Intel) an optimisation takes ~0.1 s;
loop edges use the Cauchy kernel so a false match fades instead of bending the map, and after each
optimisation the loop edges still far off (``outlier_sigmas``) are switched off, the graph is solved
again, and each switched-off edge gets a second check against that solution (back on if it agrees).
Submaps are searched for a keyframe in order of least-recently-tried, nearest first, with a window
that grows with the distance travelled since the submap (drift grows with it), or, with
``window_from_closures``, with the travel along the path through the nearest closure already optimised
(slam/drift_bound.py: a building walked round and round stays a few metres of drift from the robot); the
chain widens the radius within which submaps are candidates, so a loop with metres of drift is found.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

import se2
from slam.config import LoopClosureConfig
from slam.degeneracy import constraint_information
from slam.drift_bound import closure_drift
from slam.local_slam import LocalResult
from slam.loop_closure import LoopClosureSearch
from slam.loop_cluster import WideCandidate, accepted, implied_correction, largest_consistent_set
from slam.place_recognition import PlaceIndex
from slam.pose_graph import PoseGraph
from slam.preprocess import voxel_filter
from slam.probability_grid import release_dense_cache
from slam.refine import normal_information
from slam.submap import Submap


def _information(sigma_m: float, sigma_rad: float) -> np.ndarray:
    return np.diag([1.0 / sigma_m**2, 1.0 / sigma_m**2, 1.0 / sigma_rad**2])


class GlobalSlam:
    """Pose graph over keyframes and submaps; see the module docstring."""

    def __init__(self, cfg: LoopClosureConfig | None = None) -> None:
        self.cfg = cfg = cfg or LoopClosureConfig()
        self.graph = PoseGraph(cfg.robust_kernel, cfg.robust_delta)
        self.search = LoopClosureSearch(cfg)
        self.submaps: dict[int, Submap] = {}
        self.submap_node: dict[int, int] = {}  # submap index -> graph node
        self.submap_travel: dict[int, float] = {}  # travelled distance at the submap's last insertion [m]
        self.submap_last_keyframe: dict[int, int] = {}  # keyframe index of the submap's last insertion
        self.submap_first_keyframe: dict[int, int] = {}  # ... and of its first (the vote: submaps sharing scans)
        self.node_graph: list[int] = []  # keyframe index -> graph node
        self.node_local: list[np.ndarray] = []  # keyframe local poses (3,)
        self.node_points: list[np.ndarray] = []  # keyframe match points (K, 2) sensor frame
        self.node_travel: list[float] = []
        self.loop_min_travel_m = cfg.loop_min_travel_m
        self._far_found = 0  # accepted constraints to submaps at least loop_min_travel_m back
        self.constraints = 0  # all accepted node-to-finished-submap constraints
        self._fin_ids: list[int] = []  # finished submaps, in finishing order
        self._fin_nodes = np.zeros(0, dtype=np.int64)  # their graph nodes
        self._fin_centres = np.zeros((0, 2))  # their centres in their own frames
        self._fin_travel = np.zeros(0)  # their travel at their last insertion [m] (fixed once finished)
        self._fin_last_kf = np.zeros(0, dtype=np.int64)  # ... their last keyframe
        self._fin_try = np.zeros(0, dtype=np.int64)  # keyframe of each one's last normal search (-1: never)
        self._fin_wide_try = np.zeros(0, dtype=np.int64)  # ... and of its last wide search
        self._fin_closed = np.zeros(0)  # travel of the newest keyframe closed against each (-inf: none; drift_bound.py)
        self._fin_pos: dict[int, int] = {}  # submap index -> position in the finished list
        self._loop_pos: list[int] = []  # per loop edge: its submap's position in the finished list
        self._loop_travel: list[float] = []  # ... and its keyframe's travel
        self._since_opt = 0
        self._loops_at_opt = 0
        self.info_intra = _information(cfg.intra_sigma_m, cfg.intra_sigma_rad)
        self.info_odom = _information(cfg.odom_sigma_m, cfg.odom_sigma_rad)
        self.info_loop = _information(cfg.loop_sigma_m, cfg.loop_sigma_rad)
        self.optimizations = 0
        self._loop_edges: list[int] = []  # graph edge ids of all node-to-finished-submap constraints
        self._loop_far: list[bool] = []  # ... and whether each is a loop closure (far back in travel)
        self.removed = 0  # times an edge was switched off as inconsistent with the graph
        self.restored = 0  # times the second check switched one back on
        self._last_closure: tuple[float, float] | None = None  # (keyframe travel, submap travel) of the last closure
        self._planned: dict[tuple, object] = {}  # slamspeed: wide search results batched ahead (_search_constraints)
        self._pool: list[WideCandidate] = []  # wide matches waiting for a consistent cluster (loop_cluster.py)
        self._voted: tuple | None = None  # (candidates so far, pool size, optimisations) at the last vote
        self.wide_searches = 0
        self.log: list = []  # trusted clusters: (keyframe, travel, members, correction, pool size)
        self.wide_candidates = 0  # wide matches that reached the pool
        self.wide_clusters = 0  # clusters trusted (their closures entered the graph)
        self.wide_closures = 0  # closures that entered the graph from trusted clusters
        self.node_submaps: list[tuple[int, ...]] = []  # keyframe index -> submaps it went into
        self._finished: set[int] = set()
        # place recognition (slam/place_recognition.py): descriptors of keyframes' local clouds rank what to wide-search
        self.places = (PlaceIndex(cfg.place_rings, cfg.place_sectors, cfg.place_max_range_m)
                       if cfg.place_searches_per_node > 0 and cfg.wide_max_linear_window_m > 0 else None)
        self._place_next = 0  # next keyframe to describe (once the robot is place_window_m past it)
        self._place_points: dict[int, np.ndarray] = {}
        self._kf_arrays = (np.zeros(0), np.zeros(0, dtype=np.int64))  # keyframe travel, graph node (grown by doubling)
        self.place_searches = 0  # wide searches chosen by place recognition
        self.place_candidates = 0  # ... whose match reached the pool

    @property
    def loop_closures(self) -> int:
        """Loop-closure edges (submaps at least loop_min_travel_m back) that are on after the last check."""
        if not self._loop_edges:
            return 0
        far = np.asarray(self._loop_far)
        return int(np.count_nonzero(self.graph.active[np.asarray(self._loop_edges)] & far))

    @property
    def rejected_closures(self) -> int:
        """Loop-closure edges switched off (inconsistent with the rest of the graph)."""
        return int(np.count_nonzero(np.asarray(self._loop_far, dtype=bool))) - self.loop_closures

    def add_constraint(self, s: int, k: int, pose_in_submap: np.ndarray, loop: bool = True,
                       information: np.ndarray | None = None) -> int:
        """A node-to-finished-submap constraint: keyframe ``k`` at ``pose_in_submap`` (3,) in submap ``s``.

        Robust and checked against the graph after each optimisation (see ``optimize``). information:
        (3, 3), default the loop sigmas'. Returns the edge id.
        """
        info = self.info_loop if information is None else information
        e = self.graph.add_edge(self.submap_node[s], self.node_graph[k], pose_in_submap, info, robust=True)
        self._loop_edges.append(e)
        self._loop_far.append(bool(loop))
        pos = self._fin_pos[s]
        self._loop_pos.append(pos)
        self._loop_travel.append(self.node_travel[k])
        self.constraints += 1
        self._far_found += int(loop)
        if loop:
            self._last_closure = (self.node_travel[k], self.submap_travel[s])
        return e

    def correction(self) -> np.ndarray:
        """Local -> global transform (3,) of the newest submap."""
        if not self.submap_node:
            return np.zeros(3)
        s = max(self.submap_node)
        return se2.compose(self.submap_pose(s), se2.inverse(self.submaps[s].local_pose))

    @property
    def num_keyframes(self) -> int:
        return len(self.node_graph)

    def keyframe_pose(self, k: int) -> np.ndarray:
        """Current global pose (3,) of keyframe ``k`` (a copy)."""
        return self.graph.pose(self.node_graph[k])

    def keyframe_local_pose(self, k: int) -> np.ndarray:
        """Pose (3,) of keyframe ``k`` in the local SLAM frame, as local SLAM reported it (a copy)."""
        return self.node_local[k].copy()

    def submap_pose(self, s: int) -> np.ndarray:
        """Current global pose (3,) of submap ``s`` (a copy)."""
        return self.graph.pose(self.submap_node[s])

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
        self.node_submaps.append(tuple(result.inserted_into))
        if self.places is not None:
            if k >= len(self._kf_arrays[0]):
                grow = max(k, 256)
                self._kf_arrays = tuple(np.concatenate([a, np.zeros(grow, dtype=a.dtype)]) for a in self._kf_arrays)
            self._kf_arrays[0][k], self._kf_arrays[1][k] = travel, node
        for s in result.inserted_into:
            sm = self.submaps[s]
            self.submap_last_keyframe[s] = k
            self.submap_first_keyframe.setdefault(s, k)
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
        if self.places is not None:
            self._place_step(k)
        self._since_opt += 1
        n_opt = self.cfg.optimize_every_n_nodes
        # optimise every n nodes when a loop was closed since the last time (else the chain is already consistent)
        if self._since_opt >= n_opt and (self._far_found > self._loops_at_opt or self._since_opt >= 4 * n_opt):
            self.optimize(self.cfg.optimize_iterations)
        return k

    def _add_finished(self, sm: Submap) -> None:
        """Register a finished submap as a loop-closure candidate (arrays for the vectorised distance test)."""
        m = len(self._fin_ids)
        if m == len(self._fin_nodes):
            grow = max(m, 16)
            self._fin_nodes = np.concatenate([self._fin_nodes, np.zeros(grow, dtype=np.int64)])
            self._fin_centres = np.concatenate([self._fin_centres, np.zeros((grow, 2))])
            self._fin_travel = np.concatenate([self._fin_travel, np.zeros(grow)])
            self._fin_closed = np.concatenate([self._fin_closed, np.full(grow, -np.inf)])
            self._fin_last_kf, self._fin_try, self._fin_wide_try = (
                np.concatenate([a, np.full(grow, -1, dtype=np.int64)])
                for a in (self._fin_last_kf, self._fin_try, self._fin_wide_try))
        self._fin_ids.append(sm.index)
        self._finished.add(sm.index)
        self._fin_pos[sm.index] = m
        self._fin_nodes[m] = self.submap_node[sm.index]
        self._fin_centres[m] = sm.centre
        self._fin_travel[m] = self.submap_travel[sm.index]
        self._fin_last_kf[m] = self.submap_last_keyframe[sm.index]

    def _search_constraints(self, k: int) -> None:
        cfg = self.cfg
        node = self.node_graph[k]
        pose = self.graph.pose(node)
        m = len(self._fin_ids)
        if m == 0:
            return
        fin = self._fin_ids
        sp = self.graph.poses_of(self._fin_nodes[:m])  # (M, 3) current submap poses
        local = self._fin_centres[:m]  # (M, 2) centres in each submap's frame
        c, si = np.cos(sp[:, 2]), np.sin(sp[:, 2])
        cx = sp[:, 0] + c * local[:, 0] - si * local[:, 1]
        cy = sp[:, 1] + si * local[:, 0] + c * local[:, 1]
        dist = np.hypot(cx - pose[0], cy - pose[1])
        # the search region follows the pose uncertainty: a bound on drift growing with the travel since the
        # submap (the chain between them), so a submap that drift put far from the node is still a candidate
        chain = np.maximum(self.node_travel[k] - self._fin_travel[:m], 0.0)
        drift = np.minimum(cfg.base_linear_window_m + cfg.linear_window_per_m * chain, cfg.max_linear_window_m)
        # the windows: drift since the nearest optimised closure (drift_bound.py), or the whole chain
        grow = self.closure_drift(k, self._fin_travel[:m]) if cfg.window_from_closures else chain
        # not the submap this node just finished; least recently tried first, then nearest
        near = np.flatnonzero((dist <= cfg.max_distance_m + drift) & (self._fin_last_kf[:m] != k))
        order = near[np.lexsort((near, dist[near], self._fin_try[near]))][: cfg.max_submaps_per_node]
        coarse = None
        jobs, tried = [], []  # slamspeed: the searches run as one batch (search_many: same results, 2 threads)
        for i in order:
            s = fin[i]
            self._fin_try[i] = k
            sm = self.submaps[s]
            travel = float(chain[i])
            lin = min(cfg.base_linear_window_m + cfg.linear_window_per_m * float(grow[i]), cfg.max_linear_window_m)
            ang = min(cfg.base_angular_window_rad + cfg.angular_window_per_m * float(grow[i]), cfg.max_angular_window_rad)
            initial = se2.relative(self.submap_pose(s), pose)
            far = travel >= self.loop_min_travel_m
            if coarse is None:
                coarse = voxel_filter(self.node_points[k], cfg.search_voxel_m)
            jobs.append(("search", (sm, self.node_points[k], initial, lin, ang,
                                    cfg.global_min_score if far else cfg.min_score, coarse, far)))
            tried.append((s, sm, far))
        # slamspeed: the wide searches this keyframe will run if no closure found now moves the drift bound go
        # into the same batch; _try_wide_many takes a result from self._planned only for an identical search
        spec = self._wide_plan(k, pose, fin, chain, dist) if cfg.wide_max_linear_window_m > 0 and jobs else None
        spec_jobs = [] if spec is None else self._wide_jobs(k, spec[0], coarse)
        results = self.search.search_many(jobs + spec_jobs) if len(jobs) + len(spec_jobs) else []
        self._planned = {self._job_key(j): r for j, r in zip(spec_jobs, results[len(jobs):])}
        for (s, sm, far), res in zip(tried, results):
            if res.found:
                self.add_constraint(s, k, res.pose, far, self._match_information(sm, k, res.pose))
        if cfg.wide_max_linear_window_m > 0:
            self._search_wide(k, pose, fin, chain, cx, cy, dist, coarse)
        self._planned = {}

    def closure_drift(self, k: int, travel: np.ndarray) -> np.ndarray:
        """Travel (Q,) [m] over which keyframe ``k`` and points of the chain at ``travel`` drifted apart, through
        at most one optimised closure (slam/drift_bound.py)."""
        m = len(self._fin_ids)
        on = np.isfinite(self._fin_closed[:m])
        return closure_drift(self.node_travel[k], travel, self._fin_travel[:m][on], self._fin_closed[:m][on])

    def drift_travel(self, k: int, submap_travel: np.ndarray) -> np.ndarray:
        """Travel (M,) [m] over which keyframe ``k`` and submaps (their travel ``submap_travel``) drifted apart.

        The chain between them, or, shorter, the chain back to the last accepted loop closure, across
        it, and along the chain from its submap to each submap: a conservative bound of the graph's
        relative uncertainty that falls back after every closure (not the marginal covariance, which
        costs a factorisation per query).
        """
        chain = np.maximum(self.node_travel[k] - submap_travel, 0.0)
        if self._last_closure is None:
            return chain
        kt, st = self._last_closure
        return np.minimum(chain, max(self.node_travel[k] - kt, 0.0) + np.abs(st - submap_travel))

    def _wide_plan(self, k: int, pose: np.ndarray, fin: list[int], chain: np.ndarray, dist: np.ndarray) -> tuple | None:
        """What the wide tier searches now, changing nothing: (tries for _try_wide_many, u, wide, eligible,
        sub_travel, the tried submaps' positions in the finished list), or None if no submap is eligible."""
        cfg = self.cfg
        sub_travel = self.node_travel[k] - chain
        u = self.drift_travel(k, sub_travel)
        wide = np.minimum(cfg.base_linear_window_m + cfg.linear_window_per_m * u, cfg.wide_max_linear_window_m)
        eligible = (wide >= cfg.wide_min_window_m) & (chain >= self.loop_min_travel_m)
        m = len(fin)
        pick = np.flatnonzero(eligible & (dist <= cfg.max_distance_m + wide) & (self._fin_last_kf[:m] != k))
        if len(pick) == 0:
            return None
        picked = pick[np.lexsort((pick, dist[pick], self._fin_wide_try[pick]))][: cfg.wide_searches_per_node]
        tries = []  # least recently wide-searched first, then nearest
        for i in picked.tolist():
            ang = min(cfg.base_angular_window_rad + cfg.angular_window_per_m * float(u[i]), cfg.max_angular_window_rad)
            tries.append((fin[i], pose, float(wide[i]), ang, float(sub_travel[i]), float(wide[i]), ang))
        return tries, u, wide, eligible, sub_travel, picked

    def _search_wide(self, k: int, pose: np.ndarray, fin: list[int], chain: np.ndarray, cx: np.ndarray,
                     cy: np.ndarray, dist: np.ndarray, coarse: np.ndarray | None) -> None:
        """Wide search of the submaps the drift bound since the last closure puts beyond the normal window."""
        cfg = self.cfg
        plan = self._wide_plan(k, pose, fin, chain, dist)
        if plan is None:
            return
        tries, u, wide, eligible, sub_travel, picked = plan
        if coarse is None:
            coarse = voxel_filter(self.node_points[k], cfg.search_voxel_m)
        self._fin_wide_try[picked] = k
        self._try_wide_many(k, pose, tries, coarse)
        # hypothesis-guided verification (RRR-style): where the newest pool member says the keyframe really is,
        # search the submaps nearest that place in a small window; a right hypothesis gathers support fast
        for member in self._pool[-cfg.wide_guided_hypotheses:] if cfg.wide_guided_per_node > 0 else []:
            hyp = se2.compose(member.correction, pose)
            near = np.hypot(cx - hyp[0], cy - hyp[1])
            tried = {(c.k, c.s) for c in self._pool}
            order = [int(i) for i in np.argsort(near) if eligible[i] and near[i] <= cfg.max_distance_m
                     and (k, fin[i]) not in tried and self.submap_last_keyframe[fin[i]] != k]
            guided = []  # slamspeed: one batch (search_many)
            for i in order[: cfg.wide_guided_per_node]:
                ang = min(cfg.base_angular_window_rad + cfg.angular_window_per_m * float(u[i]), cfg.max_angular_window_rad)
                guided.append((fin[i], hyp, cfg.wide_guided_window_m, cfg.wide_guided_window_rad,
                               float(sub_travel[i]), float(wide[i]), ang))
            self._try_wide_many(k, pose, guided, coarse)
        self._vote(k)

    def _try_wide(self, k: int, pose: np.ndarray, s: int, guess: np.ndarray, lin: float, ang: float,
                  submap_travel: float, coarse: np.ndarray, bound_m: float, bound_rad: float,
                  min_score: float | None = None) -> None:
        """One wide-tier search of keyframe ``k`` (graph pose ``pose``) in submap ``s`` around ``guess``.

        A match joins the pool if it moves the keyframe no farther than the drift bound to that submap
        (``bound_m``, ``bound_rad``): a guided search (around another member's hypothesis) must not
        bring in a correction the graph's uncertainty rules out.
        """
        self._try_wide_many(k, pose, [(s, guess, lin, ang, submap_travel, bound_m, bound_rad, min_score)], coarse)

    def _try_wide_many(self, k: int, pose: np.ndarray, tries: list[tuple], coarse: np.ndarray, place: bool = False) -> None:
        """``_try_wide`` for each (s, guess, lin, ang, submap_travel, bound_m, bound_rad[, min_score]), searched as
        one batch (slamspeed: LoopClosureSearch.search_many, the same results as one after the other)."""
        jobs = self._wide_jobs(k, tries, coarse)
        self.wide_searches += len(jobs)
        planned, self._planned = self._planned, {}
        todo = [j for j in jobs if self._job_key(j) not in planned]
        done = dict(zip(map(self._job_key, todo), self.search.search_many(todo)))
        results = [planned[key] if key in planned else done[key] for key in map(self._job_key, jobs)]
        for (s, _, _, _, submap_travel, bound_m, bound_rad, *_), res in zip(tries, results):
            if not res.found:
                continue
            sm = self.submaps[s]
            sp = self.submap_pose(s)
            moved = se2.relative(pose, se2.compose(sp, res.pose))
            if math.hypot(moved[0], moved[1]) > bound_m or abs(float(moved[2])) > bound_rad:
                continue
            self.wide_candidates += 1
            self._pool.append(WideCandidate(k, s, res.pose, self._match_information(sm, k, res.pose),
                                            implied_correction(sp, res.pose, pose), self.node_travel[k],
                                            submap_travel, float(res.score), place))

    def _wide_jobs(self, k: int, tries: list[tuple], coarse: np.ndarray) -> list[tuple]:
        """search_many jobs of wide tries (s, guess, lin, ang, ...) of keyframe ``k`` (slamspeed)."""
        return [("wide", (self.submaps[s], self.node_points[k], se2.relative(self.submap_pose(s), guess), lin, ang,
                          self.cfg.wide_min_score if len(t) < 8 or t[7] is None else t[7], coarse))
                for t in tries for s, guess, lin, ang in [t[:4]]]

    @staticmethod
    def _job_key(job: tuple) -> tuple:
        """What a wide search's result depends on (submap, pose guess, window, threshold; the keyframe's
        points are the same object within one keyframe)."""
        sm, points, initial, lin, ang, min_score, coarse = job[1]
        return (sm.index, id(points), id(coarse), tuple(np.asarray(initial).tolist()), lin, ang, min_score)

    def _vote(self, k: int) -> None:
        """Drop stale pool members; trust the largest consistent cluster once it is big and spread enough."""
        cfg = self.cfg
        now = self.node_travel[k]
        self._pool = [c for c in self._pool if now - c.travel_m <= cfg.wide_pool_travel_m]
        if len(self._pool) < cfg.wide_min_cluster:
            return
        # the vote is a function of the pool and the graph's poses: with no member added or dropped and no
        # optimisation since the last vote that trusted nothing, it would trust nothing again
        state = (self.wide_candidates, len(self._pool), self.optimizations)
        if state == self._voted:
            return
        self._voted = state
        # corrections against the graph as it is now (an optimisation since may have moved both ends)
        pool = [WideCandidate(c.k, c.s, c.pose_in_submap, c.information,
                              implied_correction(self.submap_pose(c.s), c.pose_in_submap, self.keyframe_pose(c.k)),
                              c.travel_m, c.submap_travel_m, c.score, c.place) for c in self._pool]
        xy = np.array([self.keyframe_pose(c.k)[:2] for c in pool])
        members = largest_consistent_set(pool, xy, cfg.wide_consistency_m, cfg.wide_consistency_rad,
                                         cfg.wide_consistency_per_m)
        headings = np.array([self.keyframe_pose(c.k)[2] for c in pool])
        spans = ({c.s: (self.submap_first_keyframe[c.s], self.submap_last_keyframe[c.s]) for c in pool}
                 if cfg.wide_disjoint_submaps else None)
        if not accepted(pool, members, cfg.wide_min_cluster, cfg.wide_min_spread_m, headings,
                        cfg.wide_min_information * self.info_loop[0, 0], spans):
            return
        edges = [self.add_constraint(pool[i].s, pool[i].k, pool[i].pose_in_submap, True, pool[i].information)
                 for i in members]
        # a big correction gets one plain least-squares solve (the Cauchy kernel would reject a right 9 m one);
        # a small one is what the robust edges take anyway: it waits for the next periodic optimisation
        corr = pool[members[0]].correction
        if math.hypot(corr[0], corr[1]) > cfg.wide_solve_min_m or abs(float(corr[2])) > cfg.wide_solve_min_rad:
            for e in edges:
                self.graph.set_robust(e, False)
            self.optimize(cfg.wide_solve_iterations)
            for e in edges:
                self.graph.set_robust(e, True)
        self.log.append((k, self.node_travel[k], [(pool[i].k, pool[i].s, round(pool[i].score, 3)) for i in members],
                         np.round(pool[members[0]].correction, 3).tolist(), len(pool)))
        self.wide_clusters += 1
        self.wide_closures += len(edges)
        self._pool = []

    def _place_step(self, k: int) -> None:
        """Describe the keyframes the robot is now place_window_m past, and wide-search the submaps of the
        old places that look like them (within the drift bound)."""
        cfg = self.cfg
        added = 0
        while self.node_travel[k] - self.node_travel[self._place_next] >= cfg.place_window_m:
            j = self._place_next
            self._place_next += 1
            if j % cfg.every_n_nodes == 0:
                added += self._place_query(j)
        if added:
            self._vote(k)

    def _local_cloud(self, j: int) -> np.ndarray:
        """End points (N, 2) of the keyframes within place_window_m of travel of keyframe ``j``, in its frame."""
        w = self.cfg.place_window_m
        t = self.node_travel[j]
        lo = bisect.bisect_left(self.node_travel, t - w)
        hi = bisect.bisect_right(self.node_travel, t + w)
        step = max(1, (hi - lo) // 24)  # about 25 scans: the place, not every scan of it
        cache = self._place_points  # keyframe points in the local frame, each transformed once
        for i in [i for i in cache if i < lo]:
            del cache[i]
        parts = []
        for i in range(lo, hi, step):
            pts = cache.get(i)
            if pts is None:
                pts = cache[i] = se2.transform_points(self.node_local[i], self.node_points[i])
            parts.append(pts)
        return se2.transform_points(se2.inverse(self.node_local[j]), np.concatenate(parts))

    def _place_query(self, j: int) -> int:
        """Rank old keyframes by descriptor distance to keyframe ``j``'s place; wide-search the best ones'
        submaps. Returns how many matches reached the pool."""
        cfg = self.cfg
        places = self.places
        desc = places.describe(self._local_cloud(j))
        found = 0
        n = len(places)
        last = self._last_closure
        if n and (last is None or self.node_travel[j] - last[0] >= cfg.place_min_travel_m):
            kf = places.keyframe_array()
            travel = self._kf_arrays[0][kf]
            eligible = self.node_travel[j] - travel >= self.loop_min_travel_m + 2 * cfg.place_window_m
            pose = self.keyframe_pose(j)
            if eligible.any():
                old = self.graph.poses_of(self._kf_arrays[1][kf])
                u = self.drift_travel(j, travel)
                bound = np.minimum(cfg.base_linear_window_m + cfg.linear_window_per_m * u, cfg.wide_max_linear_window_m)
                eligible &= np.hypot(old[:, 0] - pose[0], old[:, 1] - pose[1]) <= bound + cfg.place_window_m
                eligible &= bound >= cfg.place_min_window_m
            chosen: list[tuple[int, int, float]] = []
            for i, d, yaw in places.query(desc, eligible, cfg.place_prefilter, 4 * cfg.place_searches_per_node):
                if d > cfg.place_max_distance or len(chosen) >= cfg.place_searches_per_node:
                    break
                for s in self.node_submaps[i]:
                    if (s in self._finished and s not in {c[1] for c in chosen} and self.submap_last_keyframe[s] != j
                            and self.node_travel[j] - self.submap_travel[s] >= self.loop_min_travel_m):
                        chosen.append((i, s, yaw))
                        break
            coarse = voxel_filter(self.node_points[j], cfg.search_voxel_m) if chosen else None
            tries = []  # slamspeed: searched as one batch (_try_wide_many: the same results, two threads)
            for i, s, yaw in chosen[: cfg.place_searches_per_node]:
                u_s = float(self.drift_travel(j, np.array([self.submap_travel[s]]))[0])
                wide = min(cfg.base_linear_window_m + cfg.linear_window_per_m * u_s, cfg.wide_max_linear_window_m)
                ang = min(cfg.base_angular_window_rad + cfg.angular_window_per_m * u_s, cfg.max_angular_window_rad)
                guess, lin, win = pose, wide, ang
                if cfg.place_seed_window_m > 0:  # the old keyframe's pose turned by the descriptor's yaw
                    guess = se2.compose(self.keyframe_pose(i), np.array([0.0, 0.0, yaw]))
                    lin, win = cfg.place_seed_window_m, cfg.place_seed_window_rad
                self.place_searches += 1
                tries.append((s, guess, lin, win, self.submap_travel[s], wide, ang,
                              cfg.place_min_score if cfg.place_min_score > 0 else None))
            before = self.wide_candidates
            if tries:
                self._try_wide_many(j, pose, tries, coarse, place=True)
            found += self.wide_candidates - before
        places.add(j, desc)
        self.place_candidates += found
        return found

    def _match_information(self, sm: Submap, k: int, pose_in_submap: np.ndarray) -> np.ndarray:
        """The loop information with the directions the match does not pin down weakened (slam/degeneracy.py)."""
        if self.cfg.full_information_points <= 0:
            return self.info_loop
        info, _ = normal_information(sm.grid, self.node_points[k], pose_in_submap)
        return constraint_information(info, float(pose_in_submap[2]), self.info_loop, self.cfg.full_information_points)

    def release_search_memory(self) -> None:
        """After the last keyframe: drop the loop-closure search's caches (precomputed grids, rebuilt dense
        submaps; up to ~300 MB on the hospital log) before the final optimisation and map need memory."""
        self.search.clear_cache()
        release_dense_cache()

    def optimize(self, iterations: int) -> dict:
        """Optimise the pose graph now."""
        self._since_opt = 0
        self._loops_at_opt = self._far_found
        self.optimizations += 1
        result = self.graph.optimize(max_iterations=iterations)
        if not self._loop_edges:
            return result
        edges = np.asarray(self._loop_edges)
        limit = self.cfg.outlier_sigmas**2
        # 1. outlier removal: the robust kernel has already down-weighted them; switch off what is still far off
        bad = edges[self.graph.active[edges] & (self.graph.edge_chi2(edges) > limit)]
        for e in bad:
            self.graph.set_active(int(e), False)
        self.removed += len(bad)
        if len(bad):
            result = self.graph.optimize(max_iterations=iterations)
        # 2. second check of what was removed (now or before): an edge that agrees with the graph solved
        # without it was pulled off by another one (or by a solve not yet converged): back on
        off = edges[~self.graph.active[edges]]
        back = off[self.graph.edge_chi2(off) <= limit] if len(off) else off
        for e in back:
            self.graph.set_active(int(e), True)
        self.restored += len(back)
        if len(back):
            result = self.graph.optimize(max_iterations=iterations)
        result["removed"], result["restored"] = int(len(bad)), int(len(back))
        self._refresh_closed()
        return result

    def _refresh_closed(self) -> None:
        """Newest closure per finished submap from the loop edges on after an optimisation and its check
        (drift_bound.py). A closure not yet optimised has not moved the graph: the node it searches from
        still carries the chain's drift, so it counts only from here on."""
        on = self.graph.active[np.asarray(self._loop_edges)] & np.asarray(self._loop_far, dtype=bool)
        closed = np.full(len(self._fin_closed), -np.inf)
        np.maximum.at(closed, np.asarray(self._loop_pos)[on], np.asarray(self._loop_travel)[on])
        self._fin_closed = closed

    def keyframe_poses(self) -> np.ndarray:
        """Global poses (K, 3) of all keyframes."""
        return self.graph.poses[np.asarray(self.node_graph, dtype=int)] if self.node_graph else np.zeros((0, 3))
