"""The pass/fail criteria of the biaxial study (``femdem reproduce biaxial``), on its record.

``femdem_studies.reproduce.biaxial`` measures and records (curves, ``smooth_vs_dem``,
``frictional_vs_smooth``, per run ``completed``, ``max_newton_iterations``, ``continuity``); it judges
nothing. What must hold for the paper's claims, with its thresholds, is here: :func:`checks` maps
each criterion to a bool (the names of the ``checks`` that study records written before 2026-12-24
carry), :func:`platen_checks` the frictional-vs-smooth claim on one platens comparison,
:func:`ensemble_checks` the post-peak agreement of the seed ensembles (``femdem_studies.reproduce.
biaxial_ensemble``) with :func:`ensemble_ratios` recomputed from the recorded statistics.
"""

from typing import Any

import numpy as np

__all__ = [
    "PLATEN_MARGINS",
    "SMOOTH_VS_DEM",
    "MAX_NEWTON_ITERATIONS",
    "platen_checks",
    "checks",
    "ENSEMBLE_K_SE",
    "ENSEMBLE_FLOOR_REL",
    "ENSEMBLE_BOUNDS",
    "ensemble_ratios",
    "ensemble_checks",
]

# The claim with its margins (``platen_checks``): frictional peak at most 97 % of the smooth one,
# at least one 0.2 % step earlier (axial strain 2e-3), and a dilatancy lag of at least 5 % of the
# smooth case's maximum contraction (``compare_platens``).
PLATEN_MARGINS = {"peak_ratio": 0.97, "earlier_by": 2.0e-3, "dilatancy_lag_rel": 0.05}
# smooth two-scale ≡ pure DEM: max |q_two-scale − q_DEM| below 1 % of the DEM peak
SMOOTH_VS_DEM = 0.01
# every two-scale run: the most Newton iterations of a step below this
MAX_NEWTON_ITERATIONS = 10


def platen_checks(cmp: dict[str, Any], margins: dict[str, float] = PLATEN_MARGINS) -> dict[str, bool]:
    """The paper's claim on ``compare_platens``'s result, with ``margins``: a lower peak
    (ratio ≤ ``peak_ratio``), earlier (the frictional run went through its peak, at least
    ``earlier_by`` of axial strain before the smooth maximum: a smooth run stopped while still
    rising only puts its peak later), and delayed dilatancy (``dilatancy_lag_rel`` at least
    ``dilatancy_lag_rel``; NaN, an empty window, fails)."""
    e_s, e_f = cmp["strain_at_peak"]
    return {
        "frictional_lower_peak": bool(cmp["peak_ratio"] <= margins["peak_ratio"]),
        "frictional_earlier_peak": bool(cmp["peak_inside_run"][1] and e_f <= e_s - margins["earlier_by"]),
        "frictional_delayed_dilatancy": bool(cmp["dilatancy_lag_rel"] >= margins["dilatancy_lag_rel"]),
    }


def checks(study: dict[str, Any]) -> dict[str, bool]:
    """Every criterion of a biaxial study record: smooth ≡ DEM within 1 % (against both DEM
    references), the platens claim (on the 400-grain pair in the quick version, on the two-scale
    pair in the full one), every run completed, Newton iterations below 10 and continuous curves
    for the two-scale runs (the cost variants' curves excepted)."""
    runs = study["runs"]
    d = study["smooth_vs_dem"]
    out = {
        "smooth_matches_dem_1pct": d["max_dq_over_peak"] < SMOOTH_VS_DEM,
        "smooth_matches_dem_zero_shear_strain_1pct": d["zero_shear_strain"]["max_dq_over_peak"] < SMOOTH_VS_DEM,
    }
    out.update(platen_checks(study["frictional_vs_smooth"]["400 grains" if study["quick"] else "two-scale"]))
    two = [k for k, r in runs.items() if r.get("macro_steps")]
    out["all_runs_completed"] = all(runs[k]["completed"] for k in runs)
    out["newton_iterations_below_10"] = all(runs[k]["max_newton_iterations"] < MAX_NEWTON_ITERATIONS for k in two)
    out["curves_continuous"] = all(runs[k]["continuity"]["continuous"] for k in two if not k.startswith("cost"))
    return out


# --- the seed ensembles (femdem_studies.reproduce.biaxial_ensemble; issue 21, item 3) ---------------
# The criteria (``ENSEMBLE_BOUNDS["full"]``): the mean curves of σ1 − σ3 and ε_v of the
# smooth two-scale and the pure DEM (F_xy = 0) ensembles differ at every grid strain by at most
# ENSEMBLE_K_SE combined standard errors (K √(se_s² + se_d²)) or the floor, whichever is larger:
# ENSEMBLE_FLOOR_REL of the mean DEM peak (q) or of the range of the mean DEM ε_v curve (ε_v), i.e.
# a worst ratio ≤ 1; before its own DEM run's peak every smooth run within SMOOTH_VS_DEM of that
# peak; at least 8 realizations. Measured on the full 8-seed record of 2026-12-24: worst ratio 1.11
# (q, at 7.575 %) and 1.04 (ε_v, at 11.85 %), before the peak 1.3-13.3 % (the largest where a DEM
# run slips at 1.8 % between two 0.2 % steps of the smooth run): not met yet.
# The quick bounds (3 seeds of 100-disc RVEs to 3 %) are regression bounds, not the claim:
# measured worst ratio 1.48 (q, at 2.075 %: all three DEM runs slip at 2.0-2.1 %, which the smooth
# runs' 0.2 % steps step over, and three tight pre-peak curves give a small se) and 0.36 (ε_v),
# before the peak 1.3-3.2 %; bounds about 1.4-3 times those.
ENSEMBLE_K_SE = 2.0
ENSEMBLE_FLOOR_REL = 0.03
ENSEMBLE_BOUNDS = {
    "full": {"min_seeds": 8, "mean_ratio_q": 1.0, "mean_ratio_ev": 1.0, "prepeak": SMOOTH_VS_DEM},
    "quick": {"min_seeds": 3, "mean_ratio_q": 2.0, "mean_ratio_ev": 1.0, "prepeak": 0.05},
}
ENSEMBLE_MAX_NEWTON_ITERATIONS = 15


def ensemble_ratios(study: dict[str, Any]) -> dict[str, tuple[float, float | None]]:
    """The worst |mean_s − mean_d| / max(K √(se_s² + se_d²), floor) of ``q`` and ``ev`` over the grid,
    recomputed from the recorded ensemble statistics with this module's K and floor, and its strain."""
    grid = np.asarray(study["grid"]["axial_strain"], dtype=float)
    ens = study["ensembles"]
    dem, smooth = ens["pure DEM"], ens["two-scale smooth"]
    peak = float(np.mean([p["peak"]["pure DEM"]["value"] for p in study["per_seed"]]))
    ev_dem = np.asarray(dem["ev"]["mean"], dtype=float)
    floors = {"q": ENSEMBLE_FLOOR_REL * peak, "ev": ENSEMBLE_FLOOR_REL * float(np.nanmax(ev_dem) - np.nanmin(ev_dem))}
    out: dict[str, tuple[float, float | None]] = {}
    for name, floor in floors.items():
        ms, md = (np.asarray(e[name]["mean"], dtype=float) for e in (smooth, dem))
        ss, sd = (np.nan_to_num(np.asarray(e[name]["se"], dtype=float)) for e in (smooth, dem))
        ratio = np.abs(ms - md) / np.maximum(ENSEMBLE_K_SE * np.sqrt(ss**2 + sd**2), floor)
        if not np.isfinite(ratio).any():
            out[name] = (float("nan"), None)
            continue
        k = int(np.nanargmax(ratio))
        out[name] = (float(ratio[k]), float(grid[k]))
    return out


def ensemble_checks(study: dict[str, Any]) -> dict[str, bool]:
    """The ensemble criteria on a ``biaxial_ensemble`` record, with ``ENSEMBLE_BOUNDS`` of its kind
    (full or quick): enough seeds, every run completed, every smooth run within ``prepeak`` of its
    own DEM run's peak before that peak, both mean curves' worst ratio within its bound, and Newton
    iterations of every smooth run at most 15."""
    bounds = ENSEMBLE_BOUNDS["quick" if study["quick"] else "full"]
    ratios = ensemble_ratios(study)
    runs = [r for p in study["per_seed"] for r in p["runs"].values()]
    smooth = [p["runs"]["two-scale smooth"] for p in study["per_seed"]]
    return {
        "ensemble_size": len(study["seeds"]) >= bounds["min_seeds"],
        "all_runs_completed": all(r["completed"] for r in runs),
        "prepeak_every_seed": all(p["prepeak_dq_over_dem_peak"] < bounds["prepeak"] for p in study["per_seed"]),
        "mean_q_within_tolerance": bool(ratios["q"][0] <= bounds["mean_ratio_q"]),
        "mean_ev_within_tolerance": bool(ratios["ev"][0] <= bounds["mean_ratio_ev"]),
        "newton_iterations_at_most_15": all(
            (r["newton_iterations_max"] or 0) <= ENSEMBLE_MAX_NEWTON_ITERATIONS for r in smooth
        ),
    }
