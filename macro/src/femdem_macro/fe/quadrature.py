"""Gauss quadrature rules on the reference line, square and triangle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Quadrature", "gauss_line", "gauss_square", "gauss_triangle"]


@dataclass(frozen=True)
class Quadrature:
    """A quadrature rule.

    Attributes
    ----------
    points : ndarray, shape (n_q, dim)
        Natural coordinates of the integration points.
    weights : ndarray, shape (n_q,)
        Weights; they sum to the reference measure (2 on the line, 4 on the square, 1/2 on the triangle).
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


def gauss_triangle(n_points: int) -> Quadrature:
    """Symmetric ``n_points``-point rule on the reference triangle ξ, η ≥ 0, ξ + η ≤ 1 (area 1/2).

    1 point: the centroid (exact to degree 1); 3 points: (1/6, 1/6), (2/3, 1/6), (1/6, 2/3) (degree 2);
    6 points: Strang and Fix / Dunavant's degree-4 rule, its points and weights in closed form (sqrt and
    division only, the same bits on every CPU).
    """
    if n_points == 1:
        return Quadrature(points=np.array([[1.0 / 3.0, 1.0 / 3.0]]), weights=np.array([0.5]))
    if n_points == 3:
        a, b = 1.0 / 6.0, 2.0 / 3.0
        return Quadrature(points=np.array([[a, a], [b, a], [a, b]]), weights=np.full(3, 1.0 / 6.0))
    if n_points == 6:
        r = np.sqrt(38.0 - 44.0 * np.sqrt(2.0 / 5.0))
        a, b = (8.0 - np.sqrt(10.0) + r) / 18.0, (8.0 - np.sqrt(10.0) - r) / 18.0
        rw = np.sqrt(213125.0 - 53320.0 * np.sqrt(10.0))
        wa, wb = (620.0 + rw) / 7440.0, (620.0 - rw) / 7440.0  # half of Dunavant's weights (area 1/2)
        pts = [[a, a], [1 - 2 * a, a], [a, 1 - 2 * a], [b, b], [1 - 2 * b, b], [b, 1 - 2 * b]]
        return Quadrature(points=np.array(pts), weights=np.array([wa, wa, wa, wb, wb, wb]))
    raise ValueError(f"triangle rules have 1, 3 or 6 points, got {n_points}")
