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


def _legendre(order: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points and weights: closed forms (sqrt and division only, the same bits on every
    CPU) for 1-4 points; numpy's ``leggauss`` beyond (its eigenvalue solve calls LAPACK)."""
    if order == 1:
        return np.array([0.0]), np.array([2.0])
    if order == 2:
        a = 1.0 / np.sqrt(3.0)
        return np.array([-a, a]), np.array([1.0, 1.0])
    if order == 3:
        a = np.sqrt(3.0 / 5.0)
        return np.array([-a, 0.0, a]), np.array([5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])
    if order == 4:
        r = 2.0 / 7.0 * np.sqrt(6.0 / 5.0)
        a, b = np.sqrt(3.0 / 7.0 - r), np.sqrt(3.0 / 7.0 + r)
        wa, wb = (18.0 + np.sqrt(30.0)) / 36.0, (18.0 - np.sqrt(30.0)) / 36.0
        return np.array([-b, -a, a, b]), np.array([wb, wa, wa, wb])
    return np.polynomial.legendre.leggauss(order)


def gauss_line(order: int) -> Quadrature:
    """``order``-point Gauss-Legendre rule on ξ ∈ [-1, 1] (exact to degree 2·order − 1)."""
    xi, w = _legendre(order)
    return Quadrature(points=xi[:, None], weights=w)


def gauss_square(order: int) -> Quadrature:
    """Tensor-product ``order × order`` Gauss rule on [-1, 1]².

    ``gauss_square(2)`` is the 2×2 ("four Gauss points") rule, ``gauss_square(3)`` the 3×3 rule.
    Points are ordered with ξ running fastest.
    """
    xi, w = _legendre(order)
    XI, ETA = np.meshgrid(xi, xi, indexing="xy")
    W = np.outer(w, w)
    return Quadrature(points=np.column_stack([XI.ravel(), ETA.ravel()]), weights=W.ravel())
