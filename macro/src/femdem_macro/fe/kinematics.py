"""Reference-configuration geometry at the Gauss points and the deformation gradient F = I + ∂u/∂X."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from femdem_protocol import detmath

from .element_quad import element_by_name
from .mesh import Mesh
from .quadrature import Quadrature

__all__ = ["GaussGeometry", "deformation_gradient"]


@dataclass
class GaussGeometry:
    """Cached shape-function gradients and volume weights of a mesh.

    Attributes
    ----------
    dNdX : ndarray, shape (n_el, n_q, n_en, 2)
        ∂N_a/∂X_J at every Gauss point, 1/m.
    dV : ndarray, shape (n_el, n_q)
        det(∂X/∂ξ) · w_q · thickness, m³ (per unit thickness by default: m²·1 m).
    N : ndarray, shape (n_q, n_en)
        Shape functions at the Gauss points.
    X : ndarray, shape (n_el, n_q, 2)
        Reference coordinates of the Gauss points, m.
    """

    dNdX: np.ndarray
    dV: np.ndarray
    N: np.ndarray
    X: np.ndarray

    @classmethod
    def build(cls, mesh: Mesh, quadrature: Quadrature | None = None, thickness: float = 1.0) -> GaussGeometry:
        element, _ = element_by_name(mesh.cell_type)
        q = quadrature or element.quadrature(element.default_order)
        dNdxi = element.gradient(q.points)  # (q, a, j)
        Xe = mesh.points[mesh.cells]  # (e, a, I)
        Jac = np.einsum("eaI,qaj->eqIj", Xe, dNdxi)  # ∂X_I/∂ξ_j
        detJ = Jac[..., 0, 0] * Jac[..., 1, 1] - Jac[..., 0, 1] * Jac[..., 1, 0]
        if np.any(detJ <= 0):
            bad = np.unique(np.nonzero(detJ <= 0)[0])
            raise ValueError(f"non-positive Jacobian in elements {bad[:10].tolist()}")
        invJ = detmath.inv2(Jac)  # ∂ξ_j/∂X_J (explicit 2x2 inverse: LAPACK's bits depend on the CPU)
        dNdX = np.einsum("qaj,eqjJ->eqaJ", dNdxi, invJ)
        N = element.shape(q.points)
        return cls(
            dNdX=np.ascontiguousarray(dNdX),
            dV=detJ * q.weights[None] * thickness,
            N=N,
            X=np.einsum("qa,eaI->eqI", N, Xe),
        )

    @property
    def n_points(self) -> int:
        return int(self.dV.size)


def deformation_gradient(geometry: GaussGeometry, u_el: np.ndarray) -> np.ndarray:
    """F_iJ = δ_iJ + Σ_a u_ai ∂N_a/∂X_J at all Gauss points.

    Parameters
    ----------
    u_el : ndarray, shape (n_el, n_en, 2)
        Element nodal displacements, m.

    Returns
    -------
    F : ndarray, shape (n_el, n_q, 2, 2)
    """
    return np.eye(2) + np.einsum("eai,eqaJ->eqiJ", u_el, geometry.dNdX)
