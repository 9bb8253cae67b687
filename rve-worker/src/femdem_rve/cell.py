"""Periodic 2D cell geometry: cell matrix ``h`` and deformation gradient ``F``.

Conventions
-----------
The cell matrix ``h`` (2, 2) [m] holds the two cell vectors as *columns*.  A disc's
Cartesian position is ``x = h @ s`` with reduced coordinates ``s`` (2,) in [0, 1).
Because discs are stored in reduced coordinates, a change of ``h`` maps them
affinely (homothetic displacement, as YADE's ``Cell`` with ``homoDeform``): the
fluctuating velocity ``u`` is stored separately and the total velocity is
``v = u + L x`` with the velocity gradient ``L = hdot h^-1``.

The deformation gradient of the cell relative to the reference cell ``h0`` is
``F = h h0^-1`` (rotation and shear included); the cell area per unit thickness
is ``A = |det h|`` [m^2 / m].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from femdem_protocol import detmath

__all__ = [
    "deformation_gradient",
    "cell_area",
    "cell_heights",
    "polar_path",
    "stretch_bounds",
]


def deformation_gradient(h: np.ndarray, h0: np.ndarray) -> np.ndarray:
    """Return ``F = h h0^-1`` (2, 2), dimensionless (explicit 2x2 algebra, no BLAS / LAPACK)."""
    return detmath.mm2(h, detmath.inv2(h0))


@njit(cache=True, nogil=True)
def cell_area(h):
    """Area of the cell per unit thickness, ``A = |det h|`` [m^2/m]."""
    return abs(h[0, 0] * h[1, 1] - h[0, 1] * h[1, 0])


@njit(cache=True, nogil=True)
def cell_heights(h):
    """Perpendicular heights ``(H0, H1)`` [m] of the parallelogram cell.

    ``H0 = A / |h[:, 1]|`` is the distance between the two cell faces
    ``s0 = const`` ; ``H1 = A / |h[:, 0]|`` likewise for ``s1``.  A grid of
    ``n_a`` slabs along reduced axis ``a`` has slabs of width ``H_a / n_a``,
    which stays correct for a sheared cell.
    """
    a = cell_area(h)
    return (a / np.sqrt(h[0, 1] * h[0, 1] + h[1, 1] * h[1, 1]), a / np.sqrt(h[0, 0] * h[0, 0] + h[1, 0] * h[1, 0]))


@njit(cache=True, nogil=True)
def stretch_bounds(g):
    """Principal stretches ``(lam_min, lam_max)`` of a 2x2 map ``g`` (eigen-roots of g^T g)."""
    c00 = g[0, 0] * g[0, 0] + g[1, 0] * g[1, 0]
    c11 = g[0, 1] * g[0, 1] + g[1, 1] * g[1, 1]
    c01 = g[0, 0] * g[0, 1] + g[1, 0] * g[1, 1]
    tr = 0.5 * (c00 + c11)
    disc = np.sqrt(max(0.25 * (c00 - c11) ** 2 + c01 * c01, 0.0))
    return np.sqrt(max(tr - disc, 0.0)), np.sqrt(tr + disc)


def _polar(g: np.ndarray) -> tuple[float, np.ndarray]:
    """Polar decomposition ``g = R(angle) U`` of a 2x2 matrix with det > 0 (R from the exact unit
    vector ``(a, b) / |(a, b)|``, the angle by :func:`femdem_protocol.detmath.atan2`)."""
    a = float(g[0, 0] + g[1, 1])
    b = float(g[1, 0] - g[0, 1])
    angle = detmath.atan2(b, a)
    rn = float(np.sqrt(a * a + b * b))
    c, s = a / rn, b / rn
    r = np.array([[c, -s], [s, c]])
    u = detmath.mm2(r.T, g)
    return angle, 0.5 * (u + u.T)


def polar_path(f_old: np.ndarray, f_new: np.ndarray, h0: np.ndarray, n: int) -> np.ndarray:
    """Cell matrices along the loading path from ``F_old`` to ``F_new`` in ``n`` sub-steps.

    The relative map ``G = F_new F_old^-1 = R(phi) U`` is split by polar
    decomposition; step ``k`` uses ``F_k = R(k phi / n) ((1-k/n) I + (k/n) U) F_old``.
    A pure rotation is thus applied as a rigid rotation (objective path), a pure
    stretch linearly; the last entry is exactly ``F_new h0``.

    Returns
    -------
    h_path : (n, 2, 2) float64 [m], entry ``k-1`` is the cell after sub-step ``k``.
    """
    g = detmath.mm2(f_new, detmath.inv2(f_old))
    if detmath.det2(g) <= 0.0:
        raise ValueError("dF gives det(F_new F_old^-1) <= 0: the cell would invert")
    angle, u = _polar(g)
    # all sub-steps at once (a Python loop cost ~30 µs per sub-step, i.e. 3 ms for 100)
    t = np.arange(1, n + 1, dtype=np.float64) / n
    s, c = detmath.sin_cos_array(t * angle)
    r = np.empty((n, 2, 2))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1] = c, -s, s, c
    m = (1.0 - t)[:, None, None] * np.eye(2) + t[:, None, None] * u
    out = detmath.mm2(detmath.mm2(detmath.mm2(r, m), f_old), h0)
    out[n - 1] = detmath.mm2(f_new, h0)
    return out
