"""Sparse LDL^T factorisation of a symmetric positive definite matrix made of 3x3 blocks (the pose graph's H).

H = L D L^T with L unit block lower triangular and D block diagonal (3x3 blocks): Davis's LDL
(up-looking, elimination tree; T. Davis, "Algorithm 849: a concise sparse Cholesky factorization
package", ACM TOMS 2005) carried over from scalars to the 3x3 blocks of an SE(2) pose graph.

Why not a library: on Intel's graph (6.3k nodes, 19.5k edges; the factor is only ~1.7x the matrix)
scipy's SuperLU took ~25 ms per factorisation and qdldl (scalar LDL, PyPI) ~15 ms, almost all of it
per-entry index work; the same elimination on 3x3 blocks does a ninth of it, ~3 ms (docs/slam.md,
the pose-graph speed section). The symbolic part (elimination tree, column counts) depends only on the
pattern, so it is computed once per graph structure and reused by every Levenberg-Marquardt step.
The caller orders the blocks (fill-reducing order); pivots are not permuted (H is positive definite).

Inputs are the *upper* block triangle in block-CSC form: column ``k`` holds blocks ``values[p]`` =
H[rows[p], k] for p in indptr[k]:indptr[k + 1], rows[p] <= k.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np


class BlockSymbolic(NamedTuple):
    """Pattern-only part of the factorisation: elimination tree and column pointers of L's blocks."""

    parent: np.ndarray  # (n,) int64, -1 at roots
    lp: np.ndarray  # (n + 1,) int64: block column k of L is li/lx[lp[k]:lp[k + 1]]


class BlockFactor(NamedTuple):
    """L's strictly lower blocks by column (rows li, blocks lx (nnz, 3, 3)) and D^-1 (n, 3, 3)."""

    lp: np.ndarray
    li: np.ndarray
    lx: np.ndarray
    dinv: np.ndarray


@numba.njit(cache=True, nogil=True)
def _symbolic(n, indptr, rows):  # noqa: ANN001
    parent = np.empty(n, np.int64)
    lnz = np.zeros(n, np.int64)
    flag = np.empty(n, np.int64)
    for k in range(n):
        parent[k] = -1
        flag[k] = k
        for p in range(indptr[k], indptr[k + 1]):
            i = rows[p]
            if i < k:
                while flag[i] != k:
                    if parent[i] == -1:
                        parent[i] = k
                    lnz[i] += 1
                    flag[i] = k
                    i = parent[i]
    lp = np.zeros(n + 1, np.int64)
    for k in range(n):
        lp[k + 1] = lp[k] + lnz[k]
    return parent, lp


def symbolic(indptr: np.ndarray, rows: np.ndarray) -> BlockSymbolic:
    """Elimination tree and L's block column pointers of the upper block pattern (indptr (n + 1,), rows)."""
    parent, lp = _symbolic(len(indptr) - 1, np.asarray(indptr, dtype=np.int64), np.asarray(rows, dtype=np.int64))
    return BlockSymbolic(parent, lp)


@numba.njit(cache=True, nogil=True)
def _inv3(a, out):  # noqa: ANN001
    """out = a^-1 for a symmetric positive definite 3x3 block; False if a is not positive definite."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    m2 = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    if not (a[0, 0] > 0.0 and m2 > 0.0 and det > 0.0):  # leading minors (Sylvester)
        return False
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[1, 0] = c01 * inv
    out[2, 0] = c02 * inv
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv
    out[2, 2] = m2 * inv
    return True


@numba.njit(cache=True, nogil=True)
def _numeric(indptr, rows, values, diag_add, parent, lp, li, lx, dinv):  # noqa: ANN001
    """Up-looking block LDL^T of H + diag(diag_add (n, 3)); returns n, or the block column that failed."""
    n = len(indptr) - 1
    y = np.zeros((n, 3, 3))
    pattern = np.empty(n, np.int64)
    flag = np.empty(n, np.int64)
    lnz = np.zeros(n, np.int64)
    dk = np.empty((3, 3))
    lki = np.empty((3, 3))
    zi = np.empty((3, 3))
    for k in range(n):
        top = n
        flag[k] = k
        for p in range(indptr[k], indptr[k + 1]):
            i = rows[p]
            if i > k:
                continue
            for a in range(3):
                for b in range(3):
                    y[i, a, b] += values[p, a, b]
            ln = 0
            while flag[i] != k:  # the path up the elimination tree is row k's pattern in L
                pattern[ln] = i
                ln += 1
                flag[i] = k
                i = parent[i]
            while ln > 0:
                top -= 1
                ln -= 1
                pattern[top] = pattern[ln]
        for a in range(3):
            for b in range(3):
                dk[a, b] = y[k, a, b]
                y[k, a, b] = 0.0
            dk[a, a] += diag_add[k, a]
        for t in range(top, n):
            i = pattern[t]
            for a in range(3):  # Z_i = D_i L[k, i]^T, the forward substitution's value at block i
                for b in range(3):
                    zi[a, b] = y[i, a, b]
                    y[i, a, b] = 0.0
            p2 = lp[i] + lnz[i]
            for p in range(lp[i], p2):  # y[r] -= L[r, i] Z_i
                r = li[p]
                for a in range(3):
                    for b in range(3):
                        y[r, a, b] -= lx[p, a, 0] * zi[0, b] + lx[p, a, 1] * zi[1, b] + lx[p, a, 2] * zi[2, b]
            di = dinv[i]
            for a in range(3):  # L[k, i] = Z_i^T D_i^-1
                for b in range(3):
                    lki[a, b] = zi[0, a] * di[0, b] + zi[1, a] * di[1, b] + zi[2, a] * di[2, b]
            for a in range(3):  # D_k -= L[k, i] Z_i
                for b in range(3):
                    dk[a, b] -= lki[a, 0] * zi[0, b] + lki[a, 1] * zi[1, b] + lki[a, 2] * zi[2, b]
            li[p2] = k
            lx[p2] = lki
            lnz[i] += 1
        for a in range(3):  # symmetrise against rounding before inverting
            for b in range(a + 1, 3):
                m = 0.5 * (dk[a, b] + dk[b, a])
                dk[a, b] = m
                dk[b, a] = m
        if not _inv3(dk, dinv[k]):
            return k
    return n


def factor(sym: BlockSymbolic, indptr: np.ndarray, rows: np.ndarray, values: np.ndarray,
           diag_add: np.ndarray | None = None) -> BlockFactor:
    """L D L^T of H + diag(diag_add) (values (U, 3, 3) upper blocks, diag_add (n, 3) or None).

    Raises numpy.linalg.LinAlgError if the matrix is not positive definite.
    """
    n = len(indptr) - 1
    add = np.zeros((n, 3)) if diag_add is None else np.ascontiguousarray(diag_add, dtype=np.float64)
    nnz = int(sym.lp[-1])
    li, lx, dinv = np.empty(nnz, np.int64), np.empty((nnz, 3, 3)), np.empty((n, 3, 3))
    done = _numeric(np.asarray(indptr, dtype=np.int64), np.asarray(rows, dtype=np.int64),
                    np.ascontiguousarray(values, dtype=np.float64), add, sym.parent, sym.lp, li, lx, dinv)
    if done != n:
        raise np.linalg.LinAlgError(f"matrix is not positive definite (block column {done})")
    return BlockFactor(sym.lp, li, lx, dinv)


@numba.njit(cache=True, nogil=True)
def _solve(lp, li, lx, dinv, x):  # noqa: ANN001
    n = len(lp) - 1
    for j in range(n):  # L y = b, by columns
        for p in range(lp[j], lp[j + 1]):
            r = li[p]
            for a in range(3):
                x[r, a] -= lx[p, a, 0] * x[j, 0] + lx[p, a, 1] * x[j, 1] + lx[p, a, 2] * x[j, 2]
    for j in range(n):  # D z = y
        x0, x1, x2 = x[j, 0], x[j, 1], x[j, 2]
        for a in range(3):
            x[j, a] = dinv[j, a, 0] * x0 + dinv[j, a, 1] * x1 + dinv[j, a, 2] * x2
    for j in range(n - 1, -1, -1):  # L^T x = z
        for p in range(lp[j], lp[j + 1]):
            r = li[p]
            for a in range(3):
                x[j, a] -= lx[p, 0, a] * x[r, 0] + lx[p, 1, a] * x[r, 1] + lx[p, 2, a] * x[r, 2]


def solve(f: BlockFactor, b: np.ndarray) -> np.ndarray:
    """x (n, 3) with L D L^T x = b (n, 3)."""
    x = np.array(b, dtype=np.float64, order="C").reshape(-1, 3)
    _solve(f.lp, f.li, f.lx, f.dinv, x)
    return x
