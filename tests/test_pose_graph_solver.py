"""The pose graph's normal equations and block LDL^T against the old formulation (numpy Jacobians, SuperLU).

The old step: per-edge Jacobians from ``edge_jacobians``, J^T W J summed into a scalar sparse matrix
in node order, (H + lam diag H) dx = -b solved by scipy's SuperLU. The new one assembles H's 3x3
blocks in a compiled pass in a fill-reducing block order and factors them with slam/block_ldl.py.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import se2
from slam import block_ldl
from slam.pose_graph import PoseGraph, _NormalEquations, edge_errors, edge_jacobians, robust_weights


def random_graph(rng: np.random.Generator, n: int = 300, loops: int = 120, fixed: int = 1) -> PoseGraph:
    """A noisy chain of ``n`` poses with ``loops`` random long edges, headings across +-pi, some fixed nodes."""
    truth = np.cumsum(rng.normal(0.0, [0.3, 0.3, 0.4], (n, 3)), axis=0)
    truth[:, 2] = se2.wrap(truth[:, 2])
    graph = PoseGraph("cauchy", 3.0)
    for k, p in enumerate(truth):
        graph.add_node(p + rng.normal(0.0, [0.2, 0.2, 0.05]), fixed=k < fixed)
    for k in range(n - 1):
        graph.add_edge(k, k + 1, se2.relative(truth[k], truth[k + 1]), np.diag([400.0, 300.0, 900.0]), robust=False)
    for _ in range(loops):
        i, j = rng.choice(n, 2, replace=False)
        a = rng.normal(size=(3, 3))
        info = a @ a.T + np.eye(3)  # full, non-diagonal information
        graph.add_edge(int(i), int(j), se2.relative(truth[i], truth[j]) + rng.normal(0.0, 0.05, 3), info)
    return graph


def old_step(graph: PoseGraph, w: np.ndarray, lam: float) -> np.ndarray:
    """The step (free nodes, 3) as the SuperLU optimiser computed it: numpy Jacobians, scalar matrix, splu."""
    poses, ij, z, info = graph._poses.view, graph._ij.view, graph._z.view, graph._info.view
    free = ~graph._fixed.view
    err = edge_errors(poses, ij[:, 0], ij[:, 1], z)
    a, b = edge_jacobians(poses, ij[:, 0], ij[:, 1], z)
    jac = np.concatenate([a, b], axis=2)
    jtw = np.transpose(jac, (0, 2, 1)) @ (info * w[:, None, None])
    he, ge = jtw @ jac, (jtw @ err[:, :, None])[:, :, 0]
    var = np.full(len(free), -1)
    var[free] = 3 * np.arange(int(free.sum()))
    idx = (var[ij][:, :, None] + np.arange(3)).reshape(len(ij), 6)
    idx[np.repeat(var[ij] < 0, 3, axis=1)] = -1
    ok = (idx[:, :, None] >= 0) & (idx[:, None, :] >= 0)
    m = 3 * int(free.sum())
    h = sp.csc_matrix((he[ok], (np.broadcast_to(idx[:, :, None], he.shape)[ok], np.broadcast_to(idx[:, None, :], he.shape)[ok])),
                      shape=(m, m))
    g = np.bincount(idx[idx >= 0], weights=ge[idx >= 0], minlength=m)
    h = (h + sp.diags(lam * np.maximum(h.diagonal(), 1e-9))).tocsc()
    lu = spla.splu(h, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    return -lu.solve(g).reshape(-1, 3)


@pytest.mark.parametrize("seed,fixed", [(0, 1), (1, 3), (2, 1)])
def test_the_step_equals_the_old_superlu_step(seed: int, fixed: int) -> None:
    rng = np.random.default_rng(seed)
    graph = random_graph(rng, fixed=fixed)
    poses, ij, z, info = graph._poses.view, graph._ij.view, graph._z.view, graph._info.view
    err = edge_errors(poses, ij[:, 0], ij[:, 1], z)
    chi2 = np.einsum("ea,eab,eb->e", err, info, err)
    w, _ = robust_weights(chi2, "cauchy", 3.0)
    w = np.where(graph._robust.view, w, 1.0)
    w[rng.choice(len(w), 10, replace=False)] = 0.0  # switched-off edges
    system = _NormalEquations(ij, ~graph._fixed.view)
    h, g = system.assemble(poses, ij, z, info, w, err)
    for lam in (1e-4, 1.0):
        new, old = system.solve(h, g, lam), old_step(graph, w, lam)
        assert np.abs(old).max() > 1e-3  # a real step, not zero
        np.testing.assert_allclose(new, old, rtol=0, atol=1e-9 * np.abs(old).max())


def test_the_cost_kernel_equals_the_numpy_errors() -> None:
    graph = random_graph(np.random.default_rng(4))
    poses = graph._poses.view.copy()
    poses[5, 2] = np.pi - 1e-3  # an edge across the +-pi seam
    poses[6, 2] = -np.pi + 1e-3
    cost, err, _ = graph._cost(poses)
    ij, z, info = graph._ij.view, graph._z.view, graph._info.view
    ref = edge_errors(poses, ij[:, 0], ij[:, 1], z)
    np.testing.assert_allclose(err, ref, rtol=0, atol=1e-12)
    chi2 = np.einsum("ea,eab,eb->e", ref, info, ref)
    _, rho = robust_weights(chi2, "cauchy", 3.0)
    assert cost == pytest.approx(0.5 * np.where(graph._robust.view, rho, chi2).sum(), rel=1e-12)


def test_block_ldl_solves_a_random_sparse_spd_matrix_and_rejects_an_indefinite_one() -> None:
    rng = np.random.default_rng(7)
    n = 60
    dense = np.zeros((3 * n, 3 * n))
    pairs = {(i, i + 1) for i in range(n - 1)} | {tuple(sorted(rng.choice(n, 2, replace=False))) for _ in range(40)}
    for i, j in pairs:
        a = rng.normal(size=(3, 6))
        blk = a.T @ a  # each pair adds a PSD 6x6 term
        idx = np.r_[3 * i:3 * i + 3, 3 * j:3 * j + 3]
        dense[np.ix_(idx, idx)] += blk
    dense += 0.1 * np.eye(3 * n)
    cols, rows, vals = [], [], []
    for c in range(n):
        for r in range(c + 1):
            blk = dense[3 * r:3 * r + 3, 3 * c:3 * c + 3]
            if r == c or np.any(blk):
                cols.append(c), rows.append(r), vals.append(blk)
    indptr = np.searchsorted(np.asarray(cols), np.arange(n + 1))
    rows_a, vals_a = np.asarray(rows), np.asarray(vals)
    sym = block_ldl.symbolic(indptr, rows_a)
    f = block_ldl.factor(sym, indptr, rows_a, vals_a)
    b = rng.normal(size=(n, 3))
    np.testing.assert_allclose(block_ldl.solve(f, b).ravel(), np.linalg.solve(dense, b.ravel()), atol=1e-9)
    bad = vals_a.copy()
    diag = indptr[1:] - 1
    bad[diag[n // 2]] = -np.eye(3)  # a negative diagonal block: not positive definite
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        block_ldl.factor(sym, indptr, rows_a, bad)


def test_the_structure_is_kept_while_the_graph_does_not_grow_and_rebuilt_when_it_does() -> None:
    graph = random_graph(np.random.default_rng(3), n=50, loops=10)
    graph.optimize(3)
    first = graph._structure[1]
    graph.set_active(graph.num_edges - 1, False)  # switching an edge off only changes weights
    graph.optimize(3)
    assert graph._structure[1] is first
    graph.add_edge(0, 10, np.zeros(3), np.eye(3))
    graph.optimize(3)
    assert graph._structure[1] is not first and graph._structure[0] == (graph.num_nodes, graph.num_edges)
