"""Gauss-Legendre quadrature rules on the reference square and the reference line."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Quadrature", "gauss_line", "gauss_square"]


@dataclass(frozen=True)
class Quadrature:
    """A quadrature rule.

    Attributes
    ----------
    points : ndarray, shape (n_q, dim)
        Natural coordinates of the integration points.
    weights : ndarray, shape (n_q,)
        Weights; they sum to the reference measure (2 on the line, 4 on the square).
    """

    points: np.ndarray
    weights: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.weights.shape[0])


def gauss_line(order: int) -> Quadrature:
    """``order``-point Gauss-Legendre rule on ξ ∈ [-1, 1] (exact to degree 2·order − 1)."""
    xi, w = np.polynomial.legendre.leggauss(order)
    return Quadrature(points=xi[:, None], weights=w)


def gauss_square(order: int) -> Quadrature:
    """Tensor-product ``order × order`` Gauss rule on [-1, 1]².

    ``gauss_square(2)`` is the 2×2 ("four Gauss points") rule, ``gauss_square(3)`` the 3×3 rule.
    Points are ordered with ξ running fastest.
    """
    xi, w = np.polynomial.legendre.leggauss(order)
    XI, ETA = np.meshgrid(xi, xi, indexing="xy")
    W = np.outer(w, w)
    return Quadrature(points=np.column_stack([XI.ravel(), ETA.ravel()]), weights=W.ravel())
