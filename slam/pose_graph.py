"""Sparse SE(2) pose graph optimiser: Konolige et al. 2010 sparse pose adjustment (SPA) with a robust loss.

Nodes are poses [x, y, theta] in the global frame; an edge (i, j, z, Omega) says "pose j seen from
pose i is z" with information Omega (3, 3). Error (SPA, eq. 2): e_t = R_z^T (R_i^T (t_j - t_i) - t_z),
e_theta = wrap(theta_j - theta_i - theta_z). Each Levenberg-Marquardt iteration:
  1. residuals and analytic Jacobians of every edge at once (numpy, no loop over edges);
  2. IRLS weights from the robust kernel (Huber or Cauchy on sqrt(e^T Omega e)) for robust edges;
  3. the normal equations H dx = -b assembled as one COO matrix (36 entries per edge), fixed nodes
     (the first node unless others are marked) removed;
  4. (H + lambda diag(H)) dx = -b solved by SuperLU (scipy.sparse.linalg.splu, symmetric mode,
     minimum-degree ordering on A^T + A); the step is kept if the robust cost drops, else lambda grows.
Solver choice: scipy's SuperLU needs no extra dependency, runs a 14k-node / 30k-edge graph in a
fraction of a second per iteration on this machine (tests/test_pose_graph.py measures it), and keeps the
whole optimiser in ~150 lines of numpy that the tests can check against finite differences. gtsam (or
CHOLMOD via scikit-sparse) would factor faster on huge graphs, but is a heavy compiled dependency whose
SE(2) factors we would have to wrap anyway; at SLAM sizes here the assembly, not the factorisation,
dominates and is vectorised.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from se2 import wrap

KERNELS = ("huber", "cauchy")


class _Buffer:
    """A growable numpy array (amortised O(1) append)."""

    def __init__(self, shape: tuple[int, ...], dtype: type = float) -> None:
        self.data = np.zeros((16, *shape), dtype=dtype)
        self.n = 0

    def append(self, row: np.ndarray) -> int:
        if self.n == len(self.data):
            self.data = np.concatenate([self.data, np.zeros_like(self.data)])
        self.data[self.n] = row
        self.n += 1
        return self.n - 1

    @property
    def view(self) -> np.ndarray:
        return self.data[: self.n]


def edge_errors(poses: np.ndarray, i: np.ndarray, j: np.ndarray, z: np.ndarray) -> np.ndarray:
    """SPA errors (E, 3) of edges i -> j with measurements z (E, 3) at ``poses`` (N, 3)."""
    pi, pj = poses[i], poses[j]
    ci, si = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    lx, ly = ci * dx + si * dy - z[:, 0], -si * dx + ci * dy - z[:, 1]  # R_i^T (t_j - t_i) - t_z
    return np.stack([cz * lx + sz * ly, -sz * lx + cz * ly, wrap(pj[:, 2] - pi[:, 2] - z[:, 2])], axis=1)


def edge_jacobians(poses: np.ndarray, i: np.ndarray, j: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Jacobians of edge_errors w.r.t. pose i and pose j: (E, 3, 3) each."""
    pi, pj = poses[i], poses[j]
    ci, si = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    e = len(i)
    rit = np.empty((e, 2, 2))  # R_i^T
    rit[:, 0, 0], rit[:, 0, 1], rit[:, 1, 0], rit[:, 1, 1] = ci, si, -si, ci
    rzt = np.empty((e, 2, 2))  # R_z^T
    rzt[:, 0, 0], rzt[:, 0, 1], rzt[:, 1, 0], rzt[:, 1, 1] = cz, sz, -sz, cz
    rzt_rit = rzt @ rit  # (E, 2, 2)
    drit_d = np.stack([-si * dx + ci * dy, -ci * dx - si * dy], axis=1)  # d(R_i^T)/dtheta_i (t_j - t_i)
    a = np.zeros((e, 3, 3))
    b = np.zeros((e, 3, 3))
    a[:, :2, :2] = -rzt_rit
    a[:, :2, 2] = np.einsum("eab,eb->ea", rzt, drit_d)
    a[:, 2, 2] = -1.0
    b[:, :2, :2] = rzt_rit
    b[:, 2, 2] = 1.0
    return a, b


def robust_weights(chi2: np.ndarray, kernel: str, delta: float) -> tuple[np.ndarray, np.ndarray]:
    """IRLS weights rho'(chi2) and robust costs rho(chi2) for squared Mahalanobis errors (E,)."""
    if kernel == "huber":
        r = np.sqrt(chi2)
        inlier = r <= delta
        return np.where(inlier, 1.0, delta / np.maximum(r, 1e-300)), np.where(inlier, chi2, 2.0 * delta * r - delta**2)
    if kernel == "cauchy":
        return 1.0 / (1.0 + chi2 / delta**2), delta**2 * np.log1p(chi2 / delta**2)
    raise ValueError(f"unknown robust kernel '{kernel}'; valid: {', '.join(KERNELS)}")


class PoseGraph:
    """SE(2) pose graph: add nodes and relative-pose edges, then ``optimize()`` in place."""

    def __init__(self, robust_kernel: str = "huber", robust_delta: float = 3.0) -> None:
        """robust_kernel: 'huber' or 'cauchy'; robust_delta: kernel scale in sigmas (sqrt of chi2)."""
        if robust_kernel not in KERNELS:
            raise ValueError(f"unknown robust kernel '{robust_kernel}'; valid: {', '.join(KERNELS)}")
        if not robust_delta > 0:
            raise ValueError("robust_delta must be > 0")
        self.robust_kernel, self.robust_delta = robust_kernel, float(robust_delta)
        self._poses, self._fixed = _Buffer((3,)), _Buffer((), bool)
        self._ij, self._z, self._info, self._robust = _Buffer((2,), np.int64), _Buffer((3,)), _Buffer((3, 3)), _Buffer((), bool)
        self._active = _Buffer((), bool)  # edges switched off (outliers removed after optimisation) count for nothing
        self.edge_weights = np.ones(0)  # (E,) IRLS weights of the last optimize() (1 = full weight)

    @property
    def num_nodes(self) -> int:
        return self._poses.n

    @property
    def num_edges(self) -> int:
        return self._ij.n

    @property
    def poses(self) -> np.ndarray:
        """Current node poses (N, 3) [m, m, rad] (a copy)."""
        return self._poses.view.copy()

    def pose(self, i: int) -> np.ndarray:
        """Current pose (3,) of node ``i`` (a copy; cheap, unlike ``poses`` which copies all)."""
        return self._poses.data[i].copy()

    def poses_of(self, nodes: np.ndarray) -> np.ndarray:
        """Current poses (M, 3) of the nodes ``nodes`` (M,) (a copy)."""
        return self._poses.data[np.asarray(nodes, dtype=np.int64)]

    def add_node(self, pose: np.ndarray, fixed: bool = False) -> int:
        """Add a node at ``pose`` (3,); the first node is always held fixed. Returns its index."""
        pose = np.asarray(pose, dtype=float).reshape(3)
        if not np.all(np.isfinite(pose)):
            raise ValueError(f"node pose must be finite, got {pose}")
        self._fixed.append(fixed or self._poses.n == 0)
        return self._poses.append(pose)

    def set_pose(self, i: int, pose: np.ndarray) -> None:
        """Overwrite the pose (3,) of node ``i``."""
        self._check_node(i)
        self._poses.data[i] = np.asarray(pose, dtype=float).reshape(3)

    def add_edge(self, i: int, j: int, measurement: np.ndarray, information: np.ndarray, robust: bool = True) -> int:
        """Constraint: pose j in the frame of pose i is ``measurement`` (3,), information (3, 3). Returns its index."""
        n = self._poses.n
        if not (0 <= i < n and 0 <= j < n):
            raise IndexError(f"node {i if not 0 <= i < n else j} does not exist; the graph has {n} nodes")
        if i == j:
            raise ValueError(f"an edge needs two different nodes, got {i} -> {j}")
        info = np.asarray(information, dtype=float)
        z = np.asarray(measurement, dtype=float)
        if z.shape != (3,) or info.shape != (3, 3):
            raise ValueError(f"measurement must have shape (3,) and information (3, 3), got {z.shape} and {info.shape}")
        if not np.isfinite(z.sum() + info.sum()):
            raise ValueError("edge measurement and information must be finite")
        k = self._robust.append(bool(robust))
        self._active.append(True)
        self._ij.append((i, j)), self._z.append(z), self._info.append(info)
        self._info.data[k] += info.T
        self._info.data[k] *= 0.5  # symmetric part
        return k

    def set_active(self, k: int, active: bool) -> None:
        """Switch edge ``k`` on or off (an inactive edge has no weight in ``optimize``)."""
        if not 0 <= k < self._ij.n:
            raise IndexError(f"edge {k} does not exist; the graph has {self._ij.n} edges")
        self._active.data[k] = bool(active)

    def set_robust(self, k: int, robust: bool) -> None:
        """Give edge ``k`` the robust kernel (True) or plain least squares (False)."""
        if not 0 <= k < self._ij.n:
            raise IndexError(f"edge {k} does not exist; the graph has {self._ij.n} edges")
        self._robust.data[k] = bool(robust)

    @property
    def active(self) -> np.ndarray:
        """(E,) bool: which edges take part in ``optimize`` (a copy)."""
        return self._active.view.copy()

    def edge_chi2(self, edges: np.ndarray | None = None) -> np.ndarray:
        """Squared Mahalanobis errors of ``edges`` (default all) at the current poses (whether active or not)."""
        sel = slice(None) if edges is None else np.asarray(edges, dtype=np.int64)
        ij, z, info = self._ij.view[sel], self._z.view[sel], self._info.view[sel]
        err = edge_errors(self._poses.view, ij[:, 0], ij[:, 1], z)
        return np.einsum("ea,eab,eb->e", err, info, err)

    def _check_node(self, i: int) -> None:
        if not 0 <= i < self._poses.n:
            raise IndexError(f"node {i} does not exist; the graph has {self._poses.n} nodes")

    def _cost(self, poses: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Robust cost, errors (E, 3) and IRLS weights (E,) at ``poses``."""
        ij, z, info = self._ij.view, self._z.view, self._info.view
        err = edge_errors(poses, ij[:, 0], ij[:, 1], z)
        chi2 = np.einsum("ea,eab,eb->e", err, info, err)
        w, rho = robust_weights(chi2, self.robust_kernel, self.robust_delta)
        robust = self._robust.view
        w, rho = np.where(robust, w, 1.0), np.where(robust, rho, chi2)
        active = self._active.view
        w, rho = np.where(active, w, 0.0), np.where(active, rho, 0.0)
        return 0.5 * float(rho.sum()), err, w

    def optimize(self, max_iterations: int = 20, tolerance: float = 1e-9) -> dict:
        """Levenberg-Marquardt with IRLS robust weights; updates the poses in place.

        Returns dict(iterations, rejected (LM steps that raised the cost), initial_cost, final_cost, time_s).
        """
        t0 = time.perf_counter()
        poses = self._poses.view
        cost, err, w = self._cost(poses)
        result = {"iterations": 0, "rejected": 0, "initial_cost": cost, "final_cost": cost, "time_s": 0.0}
        free = ~self._fixed.view
        if self.num_edges == 0 or not free.any():
            self.edge_weights = w
            return result
        ij, z, info = self._ij.view, self._z.view, self._info.view
        system = _NormalEquations(ij, free)
        lam = 1e-4
        for it in range(max_iterations):
            a, b = edge_jacobians(poses, ij[:, 0], ij[:, 1], z)
            jac = np.concatenate([a, b], axis=2)  # (E, 3, 6)
            jtw = np.transpose(jac, (0, 2, 1)) @ (info * w[:, None, None])  # (E, 6, 3)
            h, g = system.assemble(jtw @ jac, (jtw @ err[:, :, None])[:, :, 0])
            improved = False
            while lam < 1e12:
                dx = system.solve(h, g, lam)
                trial = poses.copy()
                trial[free] += dx
                trial[:, 2] = wrap(trial[:, 2])
                new_cost, new_err, new_w = self._cost(trial)
                if new_cost <= cost:
                    improved = True
                    break
                result["rejected"] += 1
                lam *= 10.0
            result["iterations"] = it + 1
            if not improved:
                break
            poses[:] = trial
            decrease = cost - new_cost
            cost, err, w = new_cost, new_err, new_w
            lam = max(lam / 10.0, 1e-9)
            if decrease <= tolerance * max(cost, 1e-12) or np.max(np.abs(dx)) < 1e-10:
                break
        self.edge_weights = w
        result["final_cost"] = cost
        result["time_s"] = time.perf_counter() - t0
        return result


class _NormalEquations:
    """Sparsity structure of H = J^T W J for fixed edges, built once per optimize() call.

    Free nodes are numbered in a fill-reducing order (minimum degree on the node graph, 9x smaller
    than H), so SuperLU factors H in that order with no ordering of its own ("NATURAL").
    """

    def __init__(self, ij: np.ndarray, free: np.ndarray) -> None:
        n, nf = len(free), int(free.sum())
        free_ids = np.flatnonzero(free)
        both = free[ij[:, 0]] & free[ij[:, 1]]
        local = np.full(n, -1, dtype=np.int64)
        local[free_ids] = np.arange(nf)
        li, lj = local[ij[both, 0]], local[ij[both, 1]]
        adjacency = sp.coo_matrix((np.ones(len(li)), (li, lj)), shape=(nf, nf))
        adjacency = (adjacency + adjacency.T + sp.eye(nf) * (2.0 * len(li) + 1.0)).tocsc()  # diagonally dominant
        order = spla.splu(adjacency, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}).perm_c
        var = np.full(n, -1, dtype=np.int64)  # node -> its first row in H, -1 if held fixed
        var[free_ids] = 3 * order
        self.order = order  # free node k sits at block order[k] of H
        self.m = 3 * nf
        idx = (var[ij][:, :, None] + np.arange(3)).reshape(len(ij), 6)  # (E, 6) row of each Jacobian column
        idx[np.repeat(var[ij] < 0, 3, axis=1)] = -1
        self.idx, self.g_idx = idx, idx >= 0
        # H is made of 3x3 blocks: find the distinct (row block, column block) pairs on the node level,
        # then place each block's 9 entries straight into CSC arrays (columns sorted, rows sorted)
        blk = np.where(var >= 0, var // 3, -1)
        bi, bj = blk[ij[:, 0]], blk[ij[:, 1]]
        rb, cb = np.stack([bi, bi, bj, bj], axis=1), np.stack([bi, bj, bi, bj], axis=1)  # (E, 4): ii, ij, ji, jj
        self.valid = (rb >= 0) & (cb >= 0)
        keys = np.concatenate([cb[self.valid] * nf + rb[self.valid], np.arange(nf) * (nf + 1)])  # + every diagonal block
        blocks, inverse = np.unique(keys, return_inverse=True)
        bcol, brow = blocks // nf, blocks % nf
        bptr = np.searchsorted(bcol, np.arange(nf + 1))
        self.indptr = np.concatenate([[0], np.cumsum(np.repeat(3 * np.diff(bptr), 3))]).astype(np.int32)
        rank = np.arange(len(blocks)) - bptr[bcol]
        a3 = np.arange(3)
        self.pos = self.indptr[3 * bcol[:, None, None] + a3[None, None, :]] + 3 * rank[:, None, None] + a3[None, :, None]  # (U, 3 row, 3 col)
        self.nnz = int(self.indptr[-1])
        self.indices = np.empty(self.nnz, dtype=np.int32)
        self.indices[self.pos] = 3 * brow[:, None, None] + a3[None, :, None]
        self.diag_slot = self.pos[brow == bcol][:, a3, a3].ravel()
        # CSC position of every entry of every edge's 6x6 block (E, 6, 6), for one bincount per assembly
        block = np.full(self.valid.shape, -1)
        block[self.valid] = inverse[: int(self.valid.sum())]
        quad = block.reshape(-1, 2, 2)[:, :, None, :, None]  # (E, 2 row half, 1, 2 col half, 1)
        full = np.broadcast_to(quad, (len(ij), 2, 3, 2, 3)).reshape(len(ij), 6, 6)
        self.keep = full >= 0
        a6 = np.arange(6) % 3
        self.slot = self.pos[full[self.keep], np.broadcast_to(a6[:, None], full.shape)[self.keep], np.broadcast_to(a6[None, :], full.shape)[self.keep]]

    def assemble(self, h_e: np.ndarray, g_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Data of H (nnz,) from edge blocks (E, 6, 6), and gradient b (m,) from (E, 6)."""
        h = np.bincount(self.slot, weights=h_e[self.keep], minlength=self.nnz)
        g = np.bincount(self.idx[self.g_idx], weights=g_e[self.g_idx], minlength=self.m)
        return h, g

    def solve(self, h: np.ndarray, g: np.ndarray, lam: float) -> np.ndarray:
        """Step dx (free nodes, 3), in node order, solving (H + lam diag(H)) dx = -g."""
        data = h.copy()
        data[self.diag_slot] += lam * np.maximum(h[self.diag_slot], 1e-9)
        mat = sp.csc_matrix((data, self.indices, self.indptr), shape=(self.m, self.m))
        lu = spla.splu(mat, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return -lu.solve(g).reshape(-1, 3)[self.order]
