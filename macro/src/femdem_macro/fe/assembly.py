"""Vectorised assembly of internal forces and tangent stiffness with a cached CSR pattern.

Degrees of freedom: dof = 2·node + component.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp  # type: ignore[import-untyped]  # scipy ships no type information

from .kinematics import GaussGeometry

__all__ = ["Assembler"]


class Assembler:
    r"""Assemble f_int and K for one mesh; the sparsity pattern is computed once.

    .. math::
        f^{int}_{ai} = \sum_q P_{iJ}\, \partial N_a/\partial X_J\, dV_q, \qquad
        K_{aibk} = \sum_q \partial N_a/\partial X_J\, A_{iJkL}\, \partial N_b/\partial X_L\, dV_q.

    Parameters
    ----------
    cells : ndarray of int, shape (n_el, n_en)
    n_nodes : int
    geometry : GaussGeometry
    """

    def __init__(self, cells: np.ndarray, n_nodes: int, geometry: GaussGeometry):
        self.cells, self.geometry = cells, geometry
        self.n_dof = 2 * n_nodes
        n_el, n_en = cells.shape
        self.el_dofs = (2 * cells[:, :, None] + np.arange(2)).reshape(n_el, 2 * n_en)  # (e, 2·n_en)
        rows = np.repeat(self.el_dofs, 2 * n_en, axis=1).ravel()
        cols = np.tile(self.el_dofs, (1, 2 * n_en)).ravel()
        key = rows * self.n_dof + cols
        self._keys, self._inverse = np.unique(key, return_inverse=True)
        self.indices = (self._keys % self.n_dof).astype(np.int32)
        row_of = self._keys // self.n_dof
        self.indptr = np.searchsorted(row_of, np.arange(self.n_dof + 1)).astype(np.int32)
        # cached B-operator: B[e, q, (i,J), (b,k)] = δ_ik ∂N_b/∂X_J, and B^T dV
        G = geometry.dNdX  # (e, q, b, J)
        n_q = G.shape[1]
        B = np.zeros((n_el, n_q, 2, 2, n_en, 2))
        for i in range(2):
            B[:, :, i, :, :, i] = np.swapaxes(G, 2, 3)
        self._B = B.reshape(n_el, n_q, 4, 2 * n_en)
        self._BtdV = np.ascontiguousarray(np.swapaxes(self._B, 2, 3) * geometry.dV[..., None, None])

    def gather(self, u: np.ndarray) -> np.ndarray:
        """Element nodal displacements (n_el, n_en, 2) from the global vector u (n_dof,)."""
        return u.reshape(-1, 2)[self.cells]

    def internal_force(self, P: np.ndarray) -> np.ndarray:
        """Global f_int (n_dof,) from P (n_el, n_q, 2, 2), N."""
        n_el, n_q = P.shape[:2]
        # einsum, not matmul: numpy's matmul calls BLAS, whose kernels (and last bits) differ per CPU
        fe = np.einsum("eqdc,eqc->ed", self._BtdV, P.reshape(n_el, n_q, 4))  # (e, 2·n_en)
        return np.bincount(self.el_dofs.ravel(), weights=fe.ravel(), minlength=self.n_dof)

    def element_stiffness(self, A: np.ndarray) -> np.ndarray:
        """Element matrices (n_el, n_en·2, n_en·2) from A (n_el, n_q, 2, 2, 2, 2), N/m."""
        n_el, n_q = A.shape[:2]
        BtA = np.einsum("eqdc,eqcg->eqdg", self._BtdV, A.reshape(n_el, n_q, 4, 4))  # einsum: no BLAS
        return np.einsum("eqdg,eqgh->edh", BtA, self._B)

    def csr_data(self, Ke: np.ndarray) -> np.ndarray:
        """Sum element matrices into the data array of the cached CSR pattern."""
        return np.bincount(self._inverse, weights=Ke.ravel(), minlength=self._keys.size)

    def stiffness(self, A: np.ndarray) -> sp.csr_matrix:
        """Global tangent stiffness K (n_dof × n_dof, CSR), N/m."""
        return self.matrix(self.csr_data(self.element_stiffness(A)))

    def matrix(self, data: np.ndarray) -> sp.csr_matrix:
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n_dof, self.n_dof))

    def positions(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Indices into the CSR data of the entries (rows, cols); they must lie in the pattern."""
        key = rows * self.n_dof + cols
        pos = np.searchsorted(self._keys, key)
        if np.any(pos >= self._keys.size) or np.any(self._keys[np.minimum(pos, self._keys.size - 1)] != key):
            raise ValueError("entries outside the element sparsity pattern")
        return pos
