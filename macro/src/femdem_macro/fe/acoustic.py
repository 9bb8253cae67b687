r"""Acoustic tensor and loss-of-ellipticity indicator, vectorised over Gauss points.

.. math::
    Q_{ik}(n) = n_J A_{iJkL} n_L,\quad n = (\cos\theta, \sin\theta),\quad
    \theta^* = \arg\min_{\theta\in[0,\pi)} \det Q(n(\theta)).

In 2D, det Q(θ) is a trigonometric polynomial of period π with harmonics 2θ and 4θ only; it is
fitted exactly from 8 samples per point, scanned on a grid and refined by Newton iterations on
d(det Q)/dθ = 0 inside the grid bracket.
Ellipticity is lost where min det Q ≤ 0 (which hands the fallback matrix to the next step, so this
feeds the trajectory: cos / sin are :mod:`femdem_protocol.detmath`'s, the contractions einsum's, no
BLAS / LAPACK, the same bits on every CPU).
"""

from __future__ import annotations

import numpy as np

from femdem_protocol import detmath

__all__ = ["acoustic_tensor", "det_acoustic", "det_q_coefficients", "acoustic_minimum"]


def acoustic_tensor(A: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Q_ik(θ) for A (p, 2, 2, 2, 2) and angles θ (m,) in rad; returns (p, m, 2, 2), Pa."""
    s, c = detmath.sin_cos_array(np.asarray(theta, dtype=np.float64))
    n = np.stack([c, s], axis=-1)
    return np.einsum("mJ,piJkL,mL->pmik", n, A, n)


def det_acoustic(A: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """det Q(θ), shape (p, m), Pa²."""
    Q = acoustic_tensor(A, theta)
    return Q[..., 0, 0] * Q[..., 1, 1] - Q[..., 0, 1] * Q[..., 1, 0]


_SAMPLES = np.arange(8) * np.pi / 8


def _basis(th: np.ndarray) -> np.ndarray:
    th = np.asarray(th, dtype=np.float64)
    s2, c2 = detmath.sin_cos_array(2 * th)
    s4, c4 = detmath.sin_cos_array(4 * th)
    return np.stack([np.ones_like(th), c2, s2, c4, s4], -1)


# (5, 8) least-squares fit from the 8 samples, exact for the 5-term trigonometric polynomial: the
# samples are equally spaced, so the basis columns are orthogonal (squared norms 8, 4, 4, 4, 4) and
# the pseudo-inverse is diag(1/8, 1/4, 1/4, 1/4, 1/4) B^T (no LAPACK SVD)
_FIT = np.array([1 / 8, 1 / 4, 1 / 4, 1 / 4, 1 / 4])[:, None] * _basis(_SAMPLES).T


def det_q_coefficients(A: np.ndarray) -> np.ndarray:
    """Coefficients (p, 5) of det Q(θ) = c0 + c1 cos2θ + s1 sin2θ + c2 cos4θ + s2 sin4θ, Pa²."""
    return np.einsum("pm,cm->pc", det_acoustic(A, _SAMPLES), _FIT)


def acoustic_minimum(A: np.ndarray, n_scan: int = 90, n_newton: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Minimum over θ ∈ [0, π) of det Q(θ) and its angle, per point.

    The exact trigonometric polynomial is scanned on ``n_scan`` angles, then the best grid angle is
    refined by Newton iterations on d(det Q)/dθ = 0, kept inside the grid bracket ±π/n_scan
    (the refined value is used only if it is not worse than the grid value).

    Parameters
    ----------
    A : ndarray, shape (p, 2, 2, 2, 2)
        First elasticity tensor, Pa.

    Returns
    -------
    det_min : ndarray, shape (p,)
        min det Q, Pa².
    theta : ndarray, shape (p,)
        Minimising angle in [0, π), rad.
    """
    coef = det_q_coefficients(np.asarray(A, dtype=float))
    grid = np.arange(n_scan) * np.pi / n_scan
    vals = np.einsum("pc,mc->pm", coef, _basis(grid))  # (p, n_scan)
    k = np.argmin(vals, axis=1)
    h = np.pi / n_scan
    th0 = grid[k]
    th = th0.copy()
    c0, c1, s1, c2, s2 = coef.T
    for _ in range(n_newton):
        sn2, cs2 = detmath.sin_cos_array(2 * th)
        sn4, cs4 = detmath.sin_cos_array(4 * th)
        d1 = -2 * c1 * sn2 + 2 * s1 * cs2 - 4 * c2 * sn4 + 4 * s2 * cs4
        d2 = -4 * c1 * cs2 - 4 * s1 * sn2 - 16 * c2 * cs4 - 16 * s2 * sn4
        step = np.where(d2 > 0, -d1 / np.where(d2 > 0, d2, 1.0), 0.0)
        th = np.clip(th + step, th0 - h, th0 + h)
    f_new = np.einsum("pc,pc->p", coef, _basis(th))
    better = f_new <= vals[np.arange(k.size), k]
    theta = np.where(better, th, th0)
    det_min = np.where(better, f_new, vals[np.arange(k.size), k])
    return det_min, np.mod(theta, np.pi)
