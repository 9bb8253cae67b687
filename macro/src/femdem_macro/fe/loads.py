"""Pressure loads on boundary edges: dead (reference faces) or follower (current faces)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .boundary import Pressure, resolve_edges
from .element_quad import element_by_name
from .mesh import Mesh
from .quadrature import gauss_line

__all__ = ["PressureLoads"]

# outward normal times length element: n dS = R · dx/dξ dξ,  R = [[0, 1], [-1, 0]] (ccw boundary)
_R = np.array([[0.0, 1.0], [-1.0, 0.0]])


class PressureLoads:
    r"""External nodal forces of all pressure conditions.

    .. math::
        f^{ext}_{ai} = -p(t) \sum_q w_q N_a(\xi_q) R_{ij} \sum_b x_{bj} N_{b,\xi}(\xi_q),

    with x = X (dead) or x = X + u (follower). Load stiffness of the follower part (K = −∂f^{ext}/∂u):
    K_{aibj} = p(t) Σ_q w_q N_a N_{b,ξ} R_ij.
    """

    def __init__(self, mesh: Mesh, pressures: Sequence[Pressure], thickness: float = 1.0):
        _, line = element_by_name(mesh.cell_type)
        q = gauss_line(3)
        self.N = line.shape(q.points)  # (q, b)
        self.dN = line.gradient(q.points)  # (q, b)
        self.w = q.weights * thickness
        self.items = [(pr, resolve_edges(mesh, pr.edges)) for pr in pressures]
        self.X = mesh.points
        self.n_dof = 2 * mesh.n_nodes
        # constant pattern for the follower load stiffness
        self.M = np.einsum("q,qa,qb->ab", self.w, self.N, self.dN)  # (a, b)
        self.K_unit = np.einsum("ab,ij->aibj", self.M, _R)  # (a, i, b, j)

    @property
    def has_follower(self) -> bool:
        return any(pr.follower for pr, _ in self.items)

    def force(self, u: np.ndarray, t: float) -> np.ndarray:
        """f_ext (n_dof,) in N at displacement u (n_dof,) and pseudo-time t."""
        f = np.zeros(self.n_dof)
        x_all = self.X + u.reshape(-1, 2)
        for pr, edges in self.items:
            if edges.size == 0:
                continue
            x = (x_all if pr.follower else self.X)[edges]  # (e, b, j)
            tang = np.einsum("qb,ebj->eqj", self.dN, x)
            fe = -pr.p * pr.program(t) * np.einsum("q,qa,ij,eqj->eai", self.w, self.N, _R, tang)
            dofs = 2 * edges[:, :, None] + np.arange(2)
            f += np.bincount(dofs.ravel(), weights=fe.ravel(), minlength=self.n_dof)
        return f

    def stiffness_entries(self, t: float):
        """(rows, cols, values) of the follower load stiffness at t (empty if no follower)."""
        rows, cols, vals = [], [], []
        for pr, edges in self.items:
            if not pr.follower or edges.size == 0:
                continue
            d = (2 * edges[:, :, None] + np.arange(2)).reshape(edges.shape[0], -1)  # (e, a·i)
            m = d.shape[1]
            rows.append(np.repeat(d, m, axis=1).ravel())
            cols.append(np.tile(d, (1, m)).ravel())
            k = pr.p * pr.program(t) * self.K_unit.reshape(m, m)
            vals.append(np.broadcast_to(k, (edges.shape[0], m, m)).ravel())
        if not rows:
            return None
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
