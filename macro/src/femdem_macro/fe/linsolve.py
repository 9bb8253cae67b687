"""Linear algebra of the macro solve that gives the same bits on every CPU.

OpenBLAS picks its kernels by the CPU (``OPENBLAS_CORETYPE``; Haswell kernels use FMA and other
accumulation orders than the Prescott / Nehalem ones), and LAPACK's LU (``scipy.linalg.lu_factor``),
SuperLU (``scipy.sparse.linalg.splu``), ``numpy.linalg.solve`` / ``norm`` and ``@`` on float64 all call
it: measured on this host, each of them returns other last bits under another core type
(docs/reproducibility.md). Here instead:

* :class:`BandLU`: ``K`` reordered by reverse Cuthill-McKee (from the sparsity pattern only, integer
  arithmetic), then LU with partial pivoting in band storage (LINPACK's ``dgbfa`` / ``dgbsl``), a numba
  kernel without ``fastmath`` (no FMA contraction, no reassociation; the loops run in a fixed order).
  Cost ``n kl (kl + ku)`` for bandwidths ``kl, ku``: for the meshes femdem runs (up to a few thousand
  dofs, bandwidth ~ 2 (n_x + 1) nodes) a few milliseconds.
* :func:`dot`, :func:`norm`: numpy's pairwise sum of the elementwise products (its order is fixed by
  the array length, and numpy does not dispatch the float64 add reduction by CPU), no BLAS ``ddot``.
* :func:`dense_solve`: a small dense system by the same LU kernel (the secant update's Woodbury matrix).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp  # type: ignore[import-untyped]  # scipy ships no type information
from numba import njit
from scipy.sparse.csgraph import reverse_cuthill_mckee  # type: ignore[import-untyped]  # as scipy.sparse

__all__ = ["BandLU", "dot", "norm", "dense_solve"]


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``sum_i a_i b_i`` of two 1-D float arrays (pairwise summation, fixed order)."""
    return float(np.sum(np.asarray(a, dtype=np.float64) * np.asarray(b, dtype=np.float64)))


def norm(a: np.ndarray) -> float:
    """Euclidean norm of a float array (any shape), ``sqrt(dot(a, a))``."""
    a = np.asarray(a, dtype=np.float64).ravel()
    return float(np.sqrt(np.sum(a * a)))


@njit(cache=True, nogil=True)
def _band_factor(ab, kl, ku):
    """In-place LU with partial pivoting of a band matrix stored by rows: ``ab[i, j - i + kl]`` holds
    ``K[i, j]`` for ``i - kl <= j <= i + ku + kl`` (the last ``kl`` diagonals take the fill of the row
    interchanges). Returns ``(piv, mult, ok)``: ``piv[k]`` the row swapped with row k at step k,
    ``mult[k, r]`` the multiplier of row ``k + 1 + r``; ok is False for a zero pivot."""
    n = ab.shape[0]
    piv = np.zeros(n, np.int64)
    mult = np.zeros((n, max(kl, 1)))
    ok = True
    for k in range(n):
        last = min(n - 1, k + kl)
        p = k
        big = abs(ab[k, kl])
        for i in range(k + 1, last + 1):
            v = abs(ab[i, k - i + kl])
            if v > big:
                big = v
                p = i
        piv[k] = p
        jmax = min(n - 1, k + ku + kl)
        if p != k:
            for j in range(k, jmax + 1):
                t = ab[k, j - k + kl]
                ab[k, j - k + kl] = ab[p, j - p + kl]
                ab[p, j - p + kl] = t
        d = ab[k, kl]
        if d == 0.0:
            ok = False
            continue
        for i in range(k + 1, last + 1):
            m = ab[i, k - i + kl] / d
            mult[k, i - k - 1] = m
            ab[i, k - i + kl] = 0.0
            if m != 0.0:
                for j in range(k + 1, jmax + 1):
                    ab[i, j - i + kl] -= m * ab[k, j - k + kl]
    return piv, mult, ok


@njit(cache=True, nogil=True)
def _band_solve(ab, kl, ku, piv, mult, b):
    n = ab.shape[0]
    x = b.copy()
    for k in range(n):
        p = piv[k]
        if p != k:
            t = x[k]
            x[k] = x[p]
            x[p] = t
        for i in range(k + 1, min(n - 1, k + kl) + 1):
            x[i] -= mult[k, i - k - 1] * x[k]
    for k in range(n - 1, -1, -1):
        s = x[k]
        for j in range(k + 1, min(n - 1, k + ku + kl) + 1):
            s -= ab[k, j - k + kl] * x[j]
        x[k] = s / ab[k, kl]
    return x


@njit(cache=True, nogil=True)
def _bandwidths(indptr, indices, pinv):
    """Lower and upper bandwidths of the CSR matrix reordered by ``pinv`` (old index -> new index)."""
    kl = 0
    ku = 0
    for i in range(indptr.shape[0] - 1):
        r = pinv[i]
        for p in range(indptr[i], indptr[i + 1]):
            d = pinv[indices[p]] - r
            if -d > kl:
                kl = -d
            if d > ku:
                ku = d
    return kl, ku


@njit(cache=True, nogil=True)
def _to_band(indptr, indices, data, pinv, kl, ku):
    """Band storage (row r of the reordered matrix holds columns r - kl .. r + ku + kl) of a CSR matrix;
    duplicate entries are summed in the CSR order."""
    n = indptr.shape[0] - 1
    ab = np.zeros((n, 2 * kl + ku + 1))
    for i in range(n):
        r = pinv[i]
        for p in range(indptr[i], indptr[i + 1]):
            ab[r, pinv[indices[p]] - r + kl] += data[p]
    return ab


class BandLU:
    """LU factorisation of a square sparse matrix ``K`` (any scipy format), reordered by reverse
    Cuthill-McKee; :meth:`solve` gives ``K^-1 b`` with the same bits on every CPU.

    Attributes
    ----------
    perm : (n,) the ordering (new position i holds the old row / column ``perm[i]``).
    kl, ku : lower and upper bandwidths of the reordered matrix.
    diag_u : (n,) the diagonal of U (pivots), for a singularity check.
    ok : False when a pivot was exactly zero (then :meth:`solve` is not defined).
    """

    def __init__(self, K, perm: np.ndarray | None = None):
        K = sp.csr_matrix(K)
        n = K.shape[0]
        if K.shape != (n, n):
            raise ValueError(f"BandLU needs a square matrix, got shape {K.shape}")
        if perm is None:
            pattern = (abs(K) + abs(K).T).tocsr()
            perm = np.asarray(reverse_cuthill_mckee(pattern, symmetric_mode=True), dtype=np.int64)
        self.perm = np.asarray(perm, dtype=np.int64)
        pinv = np.empty(n, dtype=np.int64)
        pinv[self.perm] = np.arange(n, dtype=np.int64)
        indptr, indices = K.indptr.astype(np.int64), K.indices.astype(np.int64)
        kl, ku = _bandwidths(indptr, indices, pinv)
        self.kl, self.ku = int(kl), int(ku)
        ab = _to_band(indptr, indices, np.asarray(K.data, dtype=np.float64), pinv, self.kl, self.ku)
        self.piv, self.mult, self.ok = _band_factor(ab, self.kl, self.ku)
        self.ab = ab
        self.diag_u = ab[:, self.kl].copy()

    @property
    def shape(self) -> tuple[int, int]:
        return (self.ab.shape[0], self.ab.shape[0])

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``x = K^-1 b`` for a vector ``b`` (n,)."""
        b = np.asarray(b, dtype=np.float64)
        if b.shape != (self.ab.shape[0],):
            raise ValueError(f"BandLU.solve: right-hand side of shape {b.shape}, need ({self.ab.shape[0]},)")
        y = _band_solve(self.ab, self.kl, self.ku, self.piv, self.mult, b[self.perm])
        x = np.empty_like(y)
        x[self.perm] = y
        return x


def dense_solve(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``M^-1 b`` for a small dense square ``M`` (LU with partial pivoting, no LAPACK)."""
    M = np.asarray(M, dtype=np.float64)
    n = M.shape[0]
    lu = BandLU(sp.csr_matrix(M), perm=np.arange(n, dtype=np.int64))
    if not lu.ok:
        raise np.linalg.LinAlgError("singular matrix")
    return lu.solve(b)
