r"""Errors of a biaxial stress-strain curve against a reference curve.

Curves follow the runner's convention (compression positive): ``axial_strain`` ε1,
``volumetric_strain`` ε_v = 1 − det F (contraction positive), ``deviatoric_stress`` q = σ1 − σ3 [Pa].

* peak: q_peak = max q and the strain ε1 at which it is reached;
* dilatancy angle ψ of the post-peak range, from the slope s = dε_v/dε1 of a least-squares line
  through (ε1, ε_v) after the peak: in 2D ε_v = ε1 + ε3 and the shear strain γ = ε1 − ε3 = 2ε1 − ε_v,
  so sin ψ = −dε_v/dγ = −s / (2 − s) (positive when the sample dilates);
* whole-curve relative L2 error over the common strain range [0, min(ε1,max, ε1,max,ref)],
  with the reference interpolated (piecewise linear) onto a uniform grid of that range:

  .. math:: e_{L2} = \sqrt{\int (q - q_{ref})^2 \, dε_1 \Big/ \int q_{ref}^2 \, dε_1}.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["curve_features", "dilatancy_angle_deg", "l2_relative", "curve_errors"]

#: Fewest post-peak points for a dilatancy angle (else it is reported as None).
MIN_POST_PEAK_POINTS = 5


def _arrays(curve: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    e = np.asarray(curve["axial_strain"], dtype=float)
    q = np.asarray(curve["deviatoric_stress"], dtype=float)
    v = np.asarray(curve["volumetric_strain"], dtype=float)
    order = np.argsort(e, kind="stable")
    return e[order], q[order], v[order]


def dilatancy_angle_deg(curve: dict[str, Any], *, start_strain: float | None = None) -> float | None:
    """Dilatancy angle ψ [deg] of the range ε1 ≥ ``start_strain`` (default: the strain at peak q).

    ``None`` when the range holds fewer than :data:`MIN_POST_PEAK_POINTS` points or no strain
    increase (a curve that stops at or before its peak).
    """
    e, q, v = _arrays(curve)
    if start_strain is None:
        start_strain = float(e[int(np.argmax(q))])
    m = e >= start_strain
    if m.sum() < MIN_POST_PEAK_POINTS or np.ptp(e[m]) <= 0.0:
        return None
    s = float(np.polyfit(e[m], v[m], 1)[0])
    return math.degrees(math.asin(max(-1.0, min(1.0, -s / (2.0 - s)))))


def curve_features(curve: dict[str, Any]) -> dict[str, float | None]:
    """Peak q [Pa], strain at peak [-], final strain [-], q at the final strain [Pa], ψ [deg]."""
    e, q, _ = _arrays(curve)
    i = int(np.argmax(q))
    return {
        "peak_q": float(q[i]),
        "strain_at_peak": float(e[i]),
        "final_strain": float(e[-1]),
        "final_q": float(q[-1]),
        "dilatancy_deg": dilatancy_angle_deg(curve),
    }


def l2_relative(e_ref: np.ndarray, q_ref: np.ndarray, e: np.ndarray, q: np.ndarray, *, n: int = 400) -> float:
    """Relative L2 distance of q(ε) from q_ref(ε) over their common strain range (see module doc).

    Both curves are sorted by strain and interpolated onto ``n`` uniform points of
    [max(e_ref[0], e[0]), min(e_ref[-1], e[-1])]; NaN when that range is empty.
    """
    oe, oq = np.argsort(e_ref), np.argsort(e)
    e_ref, q_ref, e, q = (np.asarray(a, dtype=float) for a in (e_ref[oe], q_ref[oe], e[oq], q[oq]))
    lo, hi = max(e_ref[0], e[0]), min(e_ref[-1], e[-1])
    if not hi > lo:
        return float("nan")
    grid = np.linspace(lo, hi, n)
    a, b = np.interp(grid, e, q), np.interp(grid, e_ref, q_ref)
    den = np.trapezoid(b**2, grid)
    return float(math.sqrt(np.trapezoid((a - b) ** 2, grid) / den)) if den > 0 else float("nan")


def curve_errors(ref: dict[str, Any], other: dict[str, Any]) -> dict[str, float | None]:
    """Errors of ``other`` against ``ref``.

    Returns
    -------
    dict
        ``peak_q_rel`` |q_peak − q_peak,ref| / q_peak,ref [-]; ``strain_at_peak_abs`` [-];
        ``final_q_rel`` relative error of q at the common final strain [-]; ``dilatancy_abs_deg``
        |ψ − ψ_ref| [deg] (None when either has no post-peak range); ``l2_rel`` whole-curve relative
        L2 error [-]; ``l2_rel_prepeak`` the same over ε1 ≤ the reference's strain at peak (before
        the peak, where one realization reproduces itself; after it the scatter of realizations
        dominates) [-]; ``common_strain`` the upper end of the compared range [-].
    """
    fr, fo = curve_features(ref), curve_features(other)
    e_r, q_r, _ = _arrays(ref)
    e_o, q_o, _ = _arrays(other)
    pre_r = e_r <= fr["strain_at_peak"]
    pre_o = e_o <= fr["strain_at_peak"]
    common = min(e_r[-1], e_o[-1])
    q_end_r, q_end_o = float(np.interp(common, e_r, q_r)), float(np.interp(common, e_o, q_o))
    dil = None
    if fr["dilatancy_deg"] is not None and fo["dilatancy_deg"] is not None:
        dil = abs(fo["dilatancy_deg"] - fr["dilatancy_deg"])
    return {
        "peak_q_rel": abs(fo["peak_q"] - fr["peak_q"]) / fr["peak_q"],
        "strain_at_peak_abs": abs(fo["strain_at_peak"] - fr["strain_at_peak"]),
        "final_q_rel": abs(q_end_o - q_end_r) / abs(q_end_r) if q_end_r else float("nan"),
        "dilatancy_abs_deg": dil,
        "l2_rel": l2_relative(e_r, q_r, e_o, q_o),
        "l2_rel_prepeak": l2_relative(e_r[pre_r], q_r[pre_r], e_o[pre_o], q_o[pre_o])
        if pre_r.sum() > 1 and pre_o.sum() > 1
        else float("nan"),
        "common_strain": float(common),
    }
