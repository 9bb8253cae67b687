"""Grain diameters from a sieve curve (mass fraction passing against diameter).

A sieve curve ``P(d)`` gives the *mass* fraction of grains smaller than ``d``.  With
grain mass ``~ d^q`` (``q = 2`` for discs per unit thickness, ``3`` for spheres) the
*number* density of diameters is ``p(d) ~ P'(d) / d^q``; diameters are drawn by
inverse transform sampling of that density on a fine logarithmic grid.
"""

from __future__ import annotations

import numpy as np

from femdem_protocol import detmath

__all__ = ["fuller_curve", "sample_diameters"]


def fuller_curve(d_min: float, d_max: float, exponent: float = 0.5, n: int = 33):
    """Fuller-like curve ``P(d) = (d^a - d_min^a)/(d_max^a - d_min^a)`` as (n, 2) points
    ``[diameter (m), passing (-)]``."""
    d = detmath.geomspace(d_min, d_max, n)
    da = np.array([detmath.pow(float(x), float(exponent)) for x in d])
    p = (da - da[0]) / (da[-1] - da[0])
    return np.column_stack([d, p])


def sample_diameters(
    n: int, d_min: float, d_max: float, sieve, rng: np.random.Generator, mass_exponent: float = 2.0
) -> np.ndarray:
    """Draw ``n`` diameters [m] in ``[d_min, d_max]``.

    Parameters
    ----------
    sieve : None (Fuller, exponent 0.5), ``"uniform"`` (uniform in diameter, number
        weighted) or a sequence of ``(diameter_m, passing_fraction)`` points, increasing.
    rng : numpy Generator (deterministic for a given seed).
    mass_exponent : ``q`` in grain mass ``~ d^q``.

    Returns
    -------
    d : (n,) float64, sorted in decreasing order (big grains are placed first).
    """
    if not (0.0 < d_min <= d_max):
        raise ValueError("need 0 < d_min <= d_max")
    if d_min == d_max:
        return np.full(n, d_min)
    if isinstance(sieve, str):
        if sieve != "uniform":
            raise ValueError(f"unknown sieve {sieve!r}")
        d = d_min + (d_max - d_min) * rng.random(n)
        return np.sort(d)[::-1].copy()
    pts = fuller_curve(d_min, d_max) if sieve is None else np.asarray(sieve, float)
    if pts.ndim != 2 or pts.shape[1] != 2 or np.any(np.diff(pts[:, 0]) <= 0):
        raise ValueError("sieve must be (k, 2) points with increasing diameters")
    grid = detmath.geomspace(d_min, d_max, 4097)  # not numpy's: its power loop differs per CPU
    passing = np.interp(grid, pts[:, 0], pts[:, 1])
    dmass = np.diff(passing)
    mid = np.sqrt(grid[1:] * grid[:-1])
    q = float(mass_exponent)
    midq = mid * mid if q == 2.0 else mid * mid * mid if q == 3.0 else np.array([detmath.pow(float(x), q) for x in mid])
    w = np.maximum(dmass, 0.0) / midq
    cdf = np.concatenate([[0.0], np.cumsum(w)])
    cdf /= cdf[-1]
    d = np.interp(rng.random(n), cdf, grid)
    return np.sort(d)[::-1].copy()
