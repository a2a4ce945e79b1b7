"""Aggregation multigrid for the masked 5-point Laplacian on a grid (no ROS imports).

The operator is ``A u = b`` over every cell of an (H, W) grid: cells in ``unknown`` carry the
5-point Laplacian (diagonal 4, -1 to each unknown 4-neighbour; fixed neighbours are moved to
the right-hand side), every other cell is an identity row. Keeping all H x W cells as rows
lets a hierarchy built for one map precondition the next map when only a few cells changed.

Coarsening (smoothed aggregation, Vanek et al. 1996): each level groups its nodes into 2 x 2
blocks of their grid position and splits a block into its connected parts, so a 1-pixel wall
never merges the two sides; the tentative prolongation is smoothed by one damped Jacobi step
and the coarse operator is the Galerkin product. The V-cycle preconditions scipy's CG.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

COARSEST_SIZE = 600  # [nodes] solved directly (SuperLU)


@dataclass
class Level:
    """One level of the hierarchy: operator, prolongation, restriction, inverse diagonal."""

    a: sp.csr_matrix
    p: sp.csr_matrix
    r: sp.csr_matrix
    dinv: NDArray[np.float64]


@dataclass
class Hierarchy:
    """A multigrid hierarchy; ``coarse`` is the LU factorisation of the coarsest operator."""

    levels: list[Level]
    coarse: sla.SuperLU
    shape: tuple[int, int]
    sweeps: int = 1
    weight: float = 0.8
    stats: dict = field(default_factory=dict)

    def vcycle(self, b: NDArray[np.float64]) -> NDArray[np.float64]:
        """One V(sweeps, sweeps) cycle from zero: an approximation of A^-1 b."""
        return self._cycle(b, 0)

    def _cycle(self, b: NDArray[np.float64], k: int) -> NDArray[np.float64]:
        if k == len(self.levels):
            return self.coarse.solve(b)
        lv = self.levels[k]
        x = self.weight * lv.dinv * b
        for _ in range(self.sweeps - 1):
            x += self.weight * lv.dinv * (b - lv.a @ x)
        x += lv.p @ self._cycle(lv.r @ (b - lv.a @ x), k + 1)
        for _ in range(self.sweeps):
            x += self.weight * lv.dinv * (b - lv.a @ x)
        return x

    def operator(self) -> sla.LinearOperator:
        """The V-cycle as a LinearOperator (the CG preconditioner)."""
        n = self.levels[0].a.shape[0] if self.levels else self.coarse.shape[0]
        return sla.LinearOperator((n, n), matvec=self.vcycle, dtype=np.float64)


def masked_laplacian(
    unknown: NDArray[np.bool_], fixed_values: NDArray[np.float64]
) -> tuple[sp.csr_matrix, NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """The system of the discrete Laplace equation on ``unknown`` cells, all cells as rows.

    :param unknown: bool[H, W], cells whose value is solved for; the rest is fixed.
    :param fixed_values: float[H, W], the Dirichlet values of fixed cells (ignored elsewhere).
    :returns: (A, b, i, j): A (H*W square, symmetric), b, and the unknown-unknown edge list
        (flat indices, each edge once) used for aggregation.
    """
    h, w = unknown.shape
    n = h * w
    flat = np.arange(n, dtype=np.int64).reshape(h, w)
    fixed = np.where(unknown, 0.0, fixed_values)
    b = np.zeros((h, w))
    b[:, :-1] += fixed[:, 1:]
    b[:, 1:] += fixed[:, :-1]
    b[:-1, :] += fixed[1:, :]
    b[1:, :] += fixed[:-1, :]
    b = np.where(unknown, b, fixed_values).ravel()
    mh = unknown[:, :-1] & unknown[:, 1:]
    mv = unknown[:-1, :] & unknown[1:, :]
    i = np.concatenate([flat[:, :-1][mh], flat[:-1, :][mv]])
    j = np.concatenate([flat[:, 1:][mh], flat[1:, :][mv]])
    diag = np.where(unknown.ravel(), 4.0, 1.0)
    rows = np.concatenate([i, j, np.arange(n)])
    cols = np.concatenate([j, i, np.arange(n)])
    data = np.concatenate([-np.ones(2 * len(i)), diag])
    a = sp.csr_matrix((data, (rows, cols)), shape=(n, n))
    return a, b, i, j


def _aggregate(
    n: int, br: NDArray[np.int64], bc: NDArray[np.int64], i: NDArray, j: NDArray
) -> tuple[NDArray[np.int64], int, NDArray[np.int64], NDArray[np.int64]]:
    """Aggregates = connected parts of each 2 x 2 block; isolated nodes grouped per block."""
    pr, pc = br // 2, bc // 2
    same = (pr[i] == pr[j]) & (pc[i] == pc[j])
    coupled = np.zeros(n, bool)
    coupled[i] = True
    coupled[j] = True
    graph = sp.coo_matrix((np.ones(int(same.sum())), (i[same], j[same])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    # isolated (identity) nodes: one aggregate per block, keyed apart from the components
    key = np.where(coupled, comp, n + pr * (pc.max() + 1) + pc)
    _, agg = np.unique(key, return_inverse=True)
    k = int(agg.max()) + 1
    cr = np.zeros(k, np.int64)
    cc = np.zeros(k, np.int64)
    cr[agg] = pr
    cc[agg] = pc
    return agg.astype(np.int64), k, cr, cc


def build_hierarchy(
    a: sp.csr_matrix, shape: tuple[int, int], i: NDArray, j: NDArray, omega: float = 2.0 / 3.0
) -> Hierarchy:
    """Smoothed-aggregation hierarchy of ``a`` (from masked_laplacian) on a grid of ``shape``."""
    h, w = shape
    br, bc = np.divmod(np.arange(h * w, dtype=np.int64), w)
    levels: list[Level] = []
    while a.shape[0] > COARSEST_SIZE:
        n = a.shape[0]
        agg, k, br, bc = _aggregate(n, br, bc, i, j)
        if k > 0.9 * n:  # nothing left to coarsen
            break
        t = sp.csr_matrix((np.ones(n), (np.arange(n), agg)), shape=(n, k))
        dinv = 1.0 / a.diagonal()
        p = (t - sp.diags(omega * dinv) @ (a @ t)).tocsr()
        r = p.T.tocsr()
        levels.append(Level(a, p, r, dinv))
        a = (r @ a @ p).tocsr()
        a.eliminate_zeros()
        c = a.tocoo()
        off = c.row < c.col
        i, j = c.row[off].astype(np.int64), c.col[off].astype(np.int64)
    coarse = sla.splu(a.tocsc(), permc_spec='MMD_AT_PLUS_A')
    return Hierarchy(levels, coarse, shape, stats={'levels': len(levels) + 1})


def pcg(
    a: sp.csr_matrix,
    b: NDArray[np.float64],
    hierarchy: Hierarchy,
    x0: NDArray[np.float64] | None = None,
    rtol: float = 1e-10,
    maxiter: int = 200,
) -> tuple[NDArray[np.float64], int, float]:
    """CG on ``a x = b`` preconditioned by one V-cycle of ``hierarchy``.

    :returns: (x, iterations, final residual max-norm).
    """
    count = [0]

    def tick(_: NDArray) -> None:
        count[0] += 1

    x, _ = sla.cg(
        a, b, x0=x0, rtol=rtol, atol=0.0, maxiter=maxiter, M=hierarchy.operator(), callback=tick
    )
    res = float(np.abs(b - a @ x).max()) if b.size else 0.0
    return x, count[0], res
