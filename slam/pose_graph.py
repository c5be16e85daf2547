"""Sparse SE(2) pose graph optimiser: Konolige et al. 2010 sparse pose adjustment (SPA) with a robust loss.

Nodes are poses [x, y, theta] in the global frame; an edge (i, j, z, Omega) says "pose j seen from
pose i is z" with information Omega (3, 3). Error (SPA, eq. 2): e_t = R_z^T (R_i^T (t_j - t_i) - t_z),
e_theta = wrap(theta_j - theta_i - theta_z). Each Levenberg-Marquardt iteration:
  1. residuals of every edge (one compiled pass, ``_errors_chi2``; ``edge_errors`` is the numpy reference);
  2. IRLS weights from the robust kernel (Huber or Cauchy on sqrt(e^T Omega e)) for robust edges;
  3. the normal equations H dx = -b assembled straight into H's 3x3 blocks (``_assemble``: the analytic
     Jacobians of ``edge_jacobians`` per edge in registers), fixed nodes (the first node unless others
     are marked) removed, free nodes in a minimum-degree order of the node graph;
  4. (H + lambda diag(H)) dx = -b solved by a block LDL^T (slam/block_ldl.py) whose symbolic part is
     kept while the graph does not grow; the step is kept if the robust cost drops, else lambda grows.
Solver choice: scipy's SuperLU on the scalar matrix, with the structure and ordering rebuilt for
every solve, costs ~25 ms per factorisation on Intel's graph (6.3k nodes, 19.5k edges) and ~20 ms of
numpy Jacobians and assembly per step, a quarter of the whole SLAM time. The factor is only ~1.7x as dense as H, so per-entry index work dominated: the same elimination on the
3x3 blocks takes ~5-10 ms and the compiled assembly ~3 ms (tests/test_pose_graph_solver.py checks the
step against the old formulation). gtsam or CHOLMOD (scikit-sparse has no wheel; cholespy was slower
here, it redoes the analysis per call) would add a compiled dependency for no gain at these sizes.
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from se2 import wrap
from slam import block_ldl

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
        self._structure: tuple[tuple[int, int], _NormalEquations] | None = None  # ((nodes, edges), its structure)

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

    def _system(self, free: np.ndarray) -> "_NormalEquations":
        """The normal equations' structure, kept while no node or edge is added (edges switched on or off,
        robust or not, keep it: they only change weights)."""
        key = (self._poses.n, self._ij.n)
        if self._structure is None or self._structure[0] != key:
            self._structure = (key, _NormalEquations(self._ij.view, free))
        return self._structure[1]

    def _check_node(self, i: int) -> None:
        if not 0 <= i < self._poses.n:
            raise IndexError(f"node {i} does not exist; the graph has {self._poses.n} nodes")

    def _cost(self, poses: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Robust cost, errors (E, 3) and IRLS weights (E,) at ``poses``."""
        ij, z, info = self._ij.view, self._z.view, self._info.view
        err, chi2 = np.empty((len(ij), 3)), np.empty(len(ij))
        _errors_chi2(poses, ij, z, info, err, chi2)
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
        system = self._system(free)
        lam = 1e-4
        for it in range(max_iterations):
            h, g = system.assemble(poses, ij, z, info, w, err)
            improved = False
            while lam < 1e12:
                try:
                    dx = system.solve(h, g, lam)
                except np.linalg.LinAlgError:  # not positive definite at this damping: damp more
                    result["rejected"] += 1
                    lam *= 10.0
                    continue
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


@numba.njit(cache=True, nogil=True)
def _wrap(a):  # noqa: ANN001
    """se2.wrap1 in numba: [-pi, pi)."""
    if -math.pi <= a < math.pi:
        return a
    r = (a + math.pi) % (2.0 * math.pi) - math.pi
    return r - 2.0 * math.pi if r >= math.pi else r


@numba.njit(cache=True, nogil=True)
def _errors_chi2(poses, ij, z, info, err, chi2):  # noqa: ANN001
    """edge_errors and their squared Mahalanobis norms, one pass over the edges (err (E, 3), chi2 (E,) out)."""
    for e in range(len(ij)):
        i, j = ij[e, 0], ij[e, 1]
        ci, si = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        cz, sz = math.cos(z[e, 2]), math.sin(z[e, 2])
        dx, dy = poses[j, 0] - poses[i, 0], poses[j, 1] - poses[i, 1]
        lx, ly = ci * dx + si * dy - z[e, 0], -si * dx + ci * dy - z[e, 1]
        e0, e1, e2 = cz * lx + sz * ly, -sz * lx + cz * ly, _wrap(poses[j, 2] - poses[i, 2] - z[e, 2])
        err[e, 0], err[e, 1], err[e, 2] = e0, e1, e2
        m = info[e]
        chi2[e] = (e0 * (m[0, 0] * e0 + m[0, 1] * e1 + m[0, 2] * e2) + e1 * (m[1, 0] * e0 + m[1, 1] * e1 + m[1, 2] * e2)
                   + e2 * (m[2, 0] * e0 + m[2, 1] * e1 + m[2, 2] * e2))


@numba.njit(cache=True, nogil=True)
def _assemble(poses, ij, z, info, w, err, slot_ii, slot_jj, slot_off, flip, bi, bj, values, g):  # noqa: ANN001
    """Blocks of H = sum J^T (w Omega) J (values (U, 3, 3), upper triangle) and b = sum J^T (w Omega) e (g (n, 3)).

    The Jacobians are edge_jacobians' (A for pose i, B for pose j), formed per edge in registers.
    """
    values[:] = 0.0
    g[:] = 0.0
    a = np.zeros((3, 3))
    b = np.zeros((3, 3))
    wa = np.empty((3, 3))
    wb = np.empty((3, 3))
    we = np.empty(3)
    a[2, 2], b[2, 2] = -1.0, 1.0
    for e in range(len(ij)):
        if w[e] == 0.0:
            continue
        i, j = ij[e, 0], ij[e, 1]
        ci, si = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        cz, sz = math.cos(z[e, 2]), math.sin(z[e, 2])
        dx, dy = poses[j, 0] - poses[i, 0], poses[j, 1] - poses[i, 1]
        r00, r01 = cz * ci - sz * si, cz * si + sz * ci  # R_z^T R_i^T
        r10, r11 = -sz * ci - cz * si, -sz * si + cz * ci
        d0, d1 = -si * dx + ci * dy, -ci * dx - si * dy  # d(R_i^T)/dtheta_i (t_j - t_i)
        a[0, 0], a[0, 1], a[1, 0], a[1, 1] = -r00, -r01, -r10, -r11
        a[0, 2], a[1, 2] = cz * d0 + sz * d1, -sz * d0 + cz * d1
        b[0, 0], b[0, 1], b[1, 0], b[1, 1] = r00, r01, r10, r11
        m = info[e]
        for r in range(3):
            for c in range(3):
                wa[r, c] = w[e] * (m[r, 0] * a[0, c] + m[r, 1] * a[1, c] + m[r, 2] * a[2, c])
                wb[r, c] = w[e] * (m[r, 0] * b[0, c] + m[r, 1] * b[1, c] + m[r, 2] * b[2, c])
            we[r] = w[e] * (m[r, 0] * err[e, 0] + m[r, 1] * err[e, 1] + m[r, 2] * err[e, 2])
        si_, sj_, so = slot_ii[e], slot_jj[e], slot_off[e]
        for r in range(3):
            if si_ >= 0:
                g[bi[e], r] += a[0, r] * we[0] + a[1, r] * we[1] + a[2, r] * we[2]
            if sj_ >= 0:
                g[bj[e], r] += b[0, r] * we[0] + b[1, r] * we[1] + b[2, r] * we[2]
            for c in range(3):
                if si_ >= 0:
                    values[si_, r, c] += a[0, r] * wa[0, c] + a[1, r] * wa[1, c] + a[2, r] * wa[2, c]
                if sj_ >= 0:
                    values[sj_, r, c] += b[0, r] * wb[0, c] + b[1, r] * wb[1, c] + b[2, r] * wb[2, c]
                if so >= 0:  # A^T W B at (block i, block j); stored as (j, i) = its transpose when j is the lower block
                    h = a[0, r] * wb[0, c] + a[1, r] * wb[1, c] + a[2, r] * wb[2, c]
                    if flip[e]:
                        values[so, c, r] += h
                    else:
                        values[so, r, c] += h


class _NormalEquations:
    """Block structure of H = J^T W J (3x3 blocks, upper triangle) for fixed edges, and its symbolic factor.

    Built once per graph structure (PoseGraph keeps it while no node or edge is added) and used by
    every Levenberg-Marquardt step: free nodes are numbered in a fill-reducing order (minimum degree on
    the node graph, 9x smaller than H), H is assembled straight into its blocks (``_assemble``) and
    factored by the block LDL^T of slam/block_ldl.py.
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
        self.order = order  # free node k sits at block order[k] of H
        self.n = nf
        blk = np.full(n, -1, dtype=np.int64)
        blk[free_ids] = order
        self.bi, self.bj = np.ascontiguousarray(blk[ij[:, 0]]), np.ascontiguousarray(blk[ij[:, 1]])
        on = (self.bi >= 0) & (self.bj >= 0)
        lo, hi = np.minimum(self.bi, self.bj), np.maximum(self.bi, self.bj)
        keys = np.concatenate([hi[on] * nf + lo[on], np.arange(nf) * (nf + 1)])  # + every diagonal block
        blocks, inverse = np.unique(keys, return_inverse=True)
        bcol = blocks // nf
        self.rows = (blocks % nf).astype(np.int64)
        self.indptr = np.searchsorted(bcol, np.arange(nf + 1)).astype(np.int64)
        self.diag = self.indptr[1:] - 1  # the diagonal block is the last (largest row) of its column
        self.slot_off = np.full(len(ij), -1, dtype=np.int64)
        self.slot_off[on] = inverse[: int(on.sum())]
        self.flip = self.bi > self.bj
        self.slot_ii = np.where(self.bi >= 0, self.diag[np.maximum(self.bi, 0)], -1)
        self.slot_jj = np.where(self.bj >= 0, self.diag[np.maximum(self.bj, 0)], -1)
        self.symbolic = block_ldl.symbolic(self.indptr, self.rows)

    def assemble(self, poses: np.ndarray, ij: np.ndarray, z: np.ndarray, info: np.ndarray, w: np.ndarray,
                 err: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Blocks (U, 3, 3) of H and gradient b (n, 3) at ``poses`` with IRLS weights ``w`` and errors ``err``."""
        values, g = np.empty((len(self.rows), 3, 3)), np.empty((self.n, 3))
        _assemble(poses, ij, z, info, w, err, self.slot_ii, self.slot_jj, self.slot_off, self.flip, self.bi, self.bj,
                  values, g)
        return values, g

    def solve(self, h: np.ndarray, g: np.ndarray, lam: float) -> np.ndarray:
        """Step dx (free nodes, 3), in node order, solving (H + lam diag(H)) dx = -g."""
        d = h[self.diag][:, [0, 1, 2], [0, 1, 2]]  # (n, 3) diagonal of H
        f = block_ldl.factor(self.symbolic, self.indptr, self.rows, h, lam * np.maximum(d, 1e-9))
        return block_ldl.solve(f, -g)[self.order]
