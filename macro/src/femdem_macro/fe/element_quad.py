"""Isoparametric quadrilateral elements (Q4 bilinear, Q8 serendipity), their edges, and the element lookup."""

from __future__ import annotations

import numpy as np

from .element_triangle import ElementTriangle3, ElementTriangle6
from .quadrature import Quadrature, gauss_square

__all__ = ["ElementQuad4", "ElementQuad8", "ElementLine2", "ElementLine3", "element_by_name"]


class ElementQuad4:
    """Bilinear 4-node quadrilateral.

    Local nodes counter-clockwise: (-1,-1), (1,-1), (1,1), (-1,1). Edge ``k`` runs from node
    ``k`` to node ``k+1`` (see :attr:`edges`), so the reference-square boundary is ccw.
    """

    name = "quad4"
    n_nodes = 4
    nodes = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    default_order = 2

    def shape(self, xi: np.ndarray) -> np.ndarray:
        """Shape functions N_a(ξ), shape (n_q, 4) for ``xi`` of shape (n_q, 2)."""
        s, t = xi[:, :1], xi[:, 1:2]
        xa, ya = self.nodes[:, 0], self.nodes[:, 1]
        return 0.25 * (1 + s * xa) * (1 + t * ya)

    def gradient(self, xi: np.ndarray) -> np.ndarray:
        """∂N_a/∂ξ_J, shape (n_q, 4, 2)."""
        s, t = xi[:, :1], xi[:, 1:2]
        xa, ya = self.nodes[:, 0], self.nodes[:, 1]
        return np.stack([0.25 * xa * (1 + t * ya), 0.25 * ya * (1 + s * xa)], axis=-1)

    def quadrature(self, order: int) -> Quadrature:
        """The ``order`` × ``order`` Gauss rule."""
        return gauss_square(order)


class ElementQuad8:
    """8-node serendipity quadrilateral.

    Corners 0–3 as :class:`ElementQuad4`, midside nodes 4: (0,-1), 5: (1,0), 6: (0,1), 7: (-1,0)
    (Gmsh/meshio ``quad8`` ordering). Edge ``k`` is (corner k, corner k+1, midside 4+k).
    """

    name = "quad8"
    n_nodes = 8
    nodes = np.array(
        [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]
    )
    edges = np.array([[0, 1, 4], [1, 2, 5], [2, 3, 6], [3, 0, 7]])
    default_order = 2

    def shape(self, xi: np.ndarray) -> np.ndarray:
        """Shape functions N_a(ξ), shape (n_q, 8)."""
        s, t = xi[:, :1], xi[:, 1:2]
        xa, ya = self.nodes[:, 0], self.nodes[:, 1]
        corner = 0.25 * (1 + s * xa) * (1 + t * ya) * (s * xa + t * ya - 1)
        mid_s = 0.5 * (1 - s**2) * (1 + t * ya)  # nodes with ξ_a = 0
        mid_t = 0.5 * (1 + s * xa) * (1 - t**2)  # nodes with η_a = 0
        return np.where(xa == 0, mid_s, np.where(ya == 0, mid_t, corner))

    def gradient(self, xi: np.ndarray) -> np.ndarray:
        """∂N_a/∂ξ_J, shape (n_q, 8, 2)."""
        s, t = xi[:, :1], xi[:, 1:2]
        xa, ya = self.nodes[:, 0], self.nodes[:, 1]
        c_s = 0.25 * xa * (1 + t * ya) * (2 * s * xa + t * ya)
        c_t = 0.25 * ya * (1 + s * xa) * (s * xa + 2 * t * ya)
        ms_s = -s * (1 + t * ya)
        ms_t = 0.5 * (1 - s**2) * ya
        mt_s = 0.5 * xa * (1 - t**2)
        mt_t = -(1 + s * xa) * t
        d_s = np.where(xa == 0, ms_s, np.where(ya == 0, mt_s, c_s))
        d_t = np.where(xa == 0, ms_t, np.where(ya == 0, mt_t, c_t))
        return np.stack([d_s, d_t], axis=-1)

    def quadrature(self, order: int) -> Quadrature:
        """The ``order`` × ``order`` Gauss rule."""
        return gauss_square(order)


class ElementLine2:
    """2-node line (edge of Q4 and T3), nodes at ξ = -1, 1."""

    n_nodes = 2

    def shape(self, xi: np.ndarray) -> np.ndarray:
        s = xi[:, :1]
        return np.hstack([0.5 * (1 - s), 0.5 * (1 + s)])

    def gradient(self, xi: np.ndarray) -> np.ndarray:
        return np.tile(np.array([-0.5, 0.5]), (xi.shape[0], 1))


class ElementLine3:
    """3-node line (edge of Q8 and T6), nodes at ξ = -1, 1, 0 (end, end, middle)."""

    n_nodes = 3

    def shape(self, xi: np.ndarray) -> np.ndarray:
        s = xi[:, :1]
        return np.hstack([0.5 * s * (s - 1), 0.5 * s * (s + 1), 1 - s**2])

    def gradient(self, xi: np.ndarray) -> np.ndarray:
        s = xi[:, 0]
        return np.column_stack([s - 0.5, s + 0.5, -2 * s])


def element_by_name(name: str):
    """Return the element object for ``"quad4"``, ``"quad8"``, ``"triangle3"`` or ``"triangle6"`` and its
    edge element."""
    if name == "quad4":
        return ElementQuad4(), ElementLine2()
    if name == "quad8":
        return ElementQuad8(), ElementLine3()
    if name == "triangle3":
        return ElementTriangle3(), ElementLine2()
    if name == "triangle6":
        return ElementTriangle6(), ElementLine3()
    raise ValueError(f"unknown element {name!r}; expected 'quad4', 'quad8', 'triangle3' or 'triangle6'")
