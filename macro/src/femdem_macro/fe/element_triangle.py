"""Isoparametric triangles (T3 linear, T6 quadratic) on the reference triangle ξ, η ≥ 0, ξ + η ≤ 1.

Nodes and edges follow meshio's ``triangle`` / ``triangle6`` ordering (Gmsh's): corners 0: (0, 0),
1: (1, 0), 2: (0, 1) counter-clockwise, then for T6 the midside nodes 3 (edge 0–1), 4 (edge 1–2),
5 (edge 2–0). Edge ``k`` runs from corner ``k`` to corner ``k+1`` (and its midside node), so the
reference boundary is counter-clockwise and an edge's nodes are in :class:`ElementLine2` /
:class:`ElementLine3` order (end, end, middle).
"""

from __future__ import annotations

import numpy as np

from .quadrature import Quadrature, gauss_triangle

__all__ = ["ElementTriangle3", "ElementTriangle6"]


def _area_coordinates(xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """L0 = 1 − ξ − η, L1 = ξ, L2 = η, each of shape (n_q, 1)."""
    s, t = xi[:, :1], xi[:, 1:2]
    return 1.0 - s - t, s, t


class ElementTriangle3:
    """Linear 3-node triangle (constant strain): N = (1 − ξ − η, ξ, η); 1-point rule by default."""

    name = "triangle3"
    n_nodes = 3
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    edges = np.array([[0, 1], [1, 2], [2, 0]])
    default_order = 1  # points of the triangle rule (gradients are constant: one point is exact)

    def shape(self, xi: np.ndarray) -> np.ndarray:
        """Shape functions N_a(ξ), shape (n_q, 3) for ``xi`` of shape (n_q, 2)."""
        return np.hstack(_area_coordinates(xi))

    def gradient(self, xi: np.ndarray) -> np.ndarray:
        """∂N_a/∂ξ_J, shape (n_q, 3, 2) (constant)."""
        g = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])
        return np.broadcast_to(g, (xi.shape[0], 3, 2)).copy()

    def quadrature(self, order: int) -> Quadrature:
        """The ``order``-point triangle rule (1, 3 or 6 points)."""
        return gauss_triangle(order)


class ElementTriangle6:
    r"""Quadratic 6-node triangle; 3-point rule (degree 2) by default.

    Corners N_a = L_a (2 L_a − 1), midside nodes N_3 = 4 L0 L1, N_4 = 4 L1 L2, N_5 = 4 L2 L0 with
    the area coordinates L0 = 1 − ξ − η, L1 = ξ, L2 = η. The 3-point rule integrates the stiffness
    of a straight-sided element with a constant A exactly (B is linear, Bᵀ A B quadratic).
    """

    name = "triangle6"
    n_nodes = 6
    nodes = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.5, 0.0], [0.5, 0.5], [0.0, 0.5]])
    edges = np.array([[0, 1, 3], [1, 2, 4], [2, 0, 5]])
    default_order = 3

    def shape(self, xi: np.ndarray) -> np.ndarray:
        """Shape functions N_a(ξ), shape (n_q, 6)."""
        L0, L1, L2 = _area_coordinates(xi)
        return np.hstack(
            [L0 * (2 * L0 - 1), L1 * (2 * L1 - 1), L2 * (2 * L2 - 1), 4 * L0 * L1, 4 * L1 * L2, 4 * L2 * L0]
        )

    def gradient(self, xi: np.ndarray) -> np.ndarray:
        """∂N_a/∂ξ_J, shape (n_q, 6, 2); ∂L0/∂ξ = ∂L0/∂η = −1."""
        L0, L1, L2 = (c[:, 0] for c in _area_coordinates(xi))
        d_s = np.column_stack([1 - 4 * L0, 4 * L1 - 1, 0 * L2, 4 * (L0 - L1), 4 * L2, -4 * L2])
        d_t = np.column_stack([1 - 4 * L0, 0 * L1, 4 * L2 - 1, -4 * L1, 4 * L1, 4 * (L0 - L2)])
        return np.stack([d_s, d_t], axis=-1)

    def quadrature(self, order: int) -> Quadrature:
        """The ``order``-point triangle rule (1, 3 or 6 points)."""
        return gauss_triangle(order)
