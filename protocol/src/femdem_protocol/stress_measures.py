"""Stress measures of the curves in ``results.json``, the same for every kind of run.

Curve conventions: compression positive, as in soil mechanics — ``axial_strain`` = −(F̄_yy − 1),
``volumetric_strain`` = 1 − det F̄ (contraction positive), ``deviatoric_stress`` = σ1 − σ3
(principal values of the average Cauchy stress), ``mean_stress`` = −tr σ / 2, all in SI (Pa).
"""

from __future__ import annotations

import numpy as np

__all__ = ["stress_measures"]


def stress_measures(sigma: np.ndarray) -> tuple[float, float]:
    """(σ1 − σ3, p) of a 2×2 Cauchy stress (tension positive in, compression positive out) [Pa]."""
    s = 0.5 * (sigma + sigma.T)
    ev = np.linalg.eigvalsh(s)
    return float(ev[1] - ev[0]), float(-0.5 * (ev[0] + ev[1]))
