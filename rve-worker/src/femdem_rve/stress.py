"""Homogenized stress of the periodic cell (Love-Weber), tension positive.

``sigma = -(1/A) sum_c f_c (x) l_c`` with ``f_c`` the force exerted by disc i on disc j
(compression pushes j along ``l_c``) and ``l_c = h (s_j + img - s_i)`` the branch vector
from i to j; ``A = |det h|`` per metre thickness.  Tension positive, as the macro FE.
First Piola-Kirchhoff ``P = J sigma F^-T``, ``J = det F``.  The skew part
``(sigma - sigma^T)/2`` is reported (nonzero only out of equilibrium or with moments).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from femdem_protocol import detmath

from .cell import cell_area

__all__ = ["love_weber", "piola", "skew"]


@njit(cache=True, nogil=True)
def love_weber(s, h, pi, pj, img, fs, fn, radius):
    """Cauchy stress (2, 2) [Pa] from stored contact forces ``fn, fs`` (m,) [N/m]."""
    sig = np.zeros((2, 2))
    for c in range(pi.shape[0]):
        if fn[c] == 0.0 and fs[c] == 0.0:
            continue
        i = pi[c]
        j = pj[c]
        dx = s[j, 0] - s[i, 0] + img[c, 0]
        dy = s[j, 1] - s[i, 1] + img[c, 1]
        lx = h[0, 0] * dx + h[0, 1] * dy
        ly = h[1, 0] * dx + h[1, 1] * dy
        d = np.sqrt(lx * lx + ly * ly)
        nx = lx / d
        ny = ly / d
        fx = fn[c] * nx - fs[c] * ny
        fy = fn[c] * ny + fs[c] * nx
        sig[0, 0] += fx * lx
        sig[0, 1] += fx * ly
        sig[1, 0] += fy * lx
        sig[1, 1] += fy * ly
    return -sig / cell_area(h)


def piola(sigma: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``P = J sigma F^-T`` (2, 2) [Pa] (explicit 2x2 algebra: the same bits on every CPU)."""
    return detmath.det2(F) * detmath.mm2(sigma, detmath.inv2(F).swapaxes(-1, -2))


def skew(sigma: np.ndarray) -> np.ndarray:
    """Skew part ``(sigma - sigma^T) / 2`` (2, 2) [Pa]."""
    return 0.5 * (sigma - sigma.T)
