r"""Acoustic tensor and loss-of-ellipticity indicator, vectorised over Gauss points.

.. math::
    Q_{ik}(n) = n_J A_{iJkL} n_L,\quad n = (\cos\theta, \sin\theta),\quad
    \theta^* = \arg\min_{\theta\in[0,\pi)} \det Q(n(\theta)).

In 2D, det Q(θ) is a trigonometric polynomial of period π with harmonics 2θ and 4θ only; it is
fitted exactly from 8 samples per point, scanned on a fine grid and refined by golden-section search.
Ellipticity is lost where min det Q ≤ 0.
"""
from __future__ import annotations

import numpy as np

__all__ = ["acoustic_tensor", "det_acoustic", "acoustic_minimum"]

_GOLD = 0.5 * (np.sqrt(5.0) - 1.0)


def acoustic_tensor(A: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Q_ik(θ) for A (p, 2, 2, 2, 2) and angles θ (m,) in rad; returns (p, m, 2, 2), Pa."""
    n = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.einsum("mJ,piJkL,mL->pmik", n, A, n)


def det_acoustic(A: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """det Q(θ), shape (p, m), Pa²."""
    Q = acoustic_tensor(A, theta)
    return Q[..., 0, 0] * Q[..., 1, 1] - Q[..., 0, 1] * Q[..., 1, 0]


def _fourier(A: np.ndarray) -> np.ndarray:
    """Coefficients (p, 5) of det Q = c0 + c1 cos2θ + s1 sin2θ + c2 cos4θ + s2 sin4θ."""
    th = np.arange(8) * np.pi / 8
    d = det_acoustic(A, th)  # (p, 8)
    B = _basis(th)  # (8, 5)
    return d @ np.linalg.pinv(B).T


def _basis(th: np.ndarray) -> np.ndarray:
    return np.stack([np.ones_like(th), np.cos(2 * th), np.sin(2 * th), np.cos(4 * th), np.sin(4 * th)], -1)


def acoustic_minimum(A: np.ndarray, n_scan: int = 72, tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Minimum over θ ∈ [0, π) of det Q(θ) and its angle, per point.

    Parameters
    ----------
    A : ndarray, shape (p, 2, 2, 2, 2)
        First elasticity tensor, Pa.
    n_scan : int
        Grid of the initial scan; the bracket is ±π/n_scan around the best grid angle.
    tol : float
        Golden-section stop on the bracket width, rad.

    Returns
    -------
    det_min : ndarray, shape (p,)
        min det Q, Pa².
    theta : ndarray, shape (p,)
        Minimising angle in [0, π), rad.
    """
    A = np.asarray(A, dtype=float)
    coef = _fourier(A)
    grid = np.arange(n_scan) * np.pi / n_scan
    vals = coef @ _basis(grid).T  # (p, n_scan)
    k = np.argmin(vals, axis=1)
    h = np.pi / n_scan
    a, b = grid[k] - h, grid[k] + h

    def f(th):
        return np.einsum("pc,pc->p", coef, _basis(th))

    c, d = b - _GOLD * (b - a), a + _GOLD * (b - a)
    fc, fd = f(c), f(d)
    n_iter = int(np.ceil(np.log(tol / (2 * h)) / np.log(_GOLD)))
    for _ in range(max(n_iter, 1)):
        left = fc < fd
        b = np.where(left, d, b)
        a = np.where(left, a, c)
        d_new = np.where(left, c, a + _GOLD * (b - a))
        c_new = np.where(left, b - _GOLD * (b - a), d)
        fd_new = np.where(left, fc, np.nan)
        fc_new = np.where(left, np.nan, fd)
        need_c, need_d = left, ~left
        c, d = c_new, d_new
        fc = np.where(need_c, f(c), fc_new)
        fd = np.where(need_d, f(d), fd_new)
    theta = 0.5 * (a + b)
    det_min = np.minimum(f(theta), vals.min(axis=1))
    return det_min, np.mod(theta, np.pi)
