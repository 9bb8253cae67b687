"""The pass/fail criteria of the biaxial study (``femdem reproduce biaxial``), on its record.

``femdem_studies.reproduce.biaxial`` measures and records (curves, ``smooth_vs_dem``,
``frictional_vs_smooth``, per run ``completed``, ``max_newton_iterations``, ``continuity``); it judges
nothing. What must hold for the paper's claims, with its thresholds, is here: :func:`checks` maps
each criterion to a bool (the names of the ``checks`` that study records written before 2026-12-24
carry), :func:`platen_checks` the frictional-vs-smooth claim on one platens comparison.
"""
from typing import Any

__all__ = ["PLATEN_MARGINS", "SMOOTH_VS_DEM", "MAX_NEWTON_ITERATIONS", "platen_checks", "checks"]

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
