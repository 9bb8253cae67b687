"""The paper's biaxial compression test (§3, Fig. 2): pure DEM against two-scale, smooth and
frictional platen, plus the speed case at the settings common in the field (Guo & Zhao's FEMxDEM).

``reproduce_biaxial(quick)`` runs the scenes in ``scenes/`` (``--quick``: reduced RVEs and strain,
what the test suite runs), compares the curves and writes

* ``bench/results/biaxial-<date>[-quick].json``: curves, measured differences, time per step;
* ``docs/figures/biaxial-stress-strain.png`` and ``-volumetric.png`` (full run; quick runs write
  their figures into the output folder only).

Measures (compression positive): q = σ1 − σ3 against ε1, ε_v against ε1. "smooth ≡ DEM" is the
largest |q_two-scale − q_DEM| over the common strain range divided by the DEM peak; "frictional"
is compared to "smooth" by peak value, strain at peak and the strain at which dilatancy starts
(the maximum of ε_v).
"""

from __future__ import annotations

import datetime as _dt
import json
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from femdem_protocol.scene import parse_scene

from .run_record import write_json_atomic
from .runner import execute

__all__ = ["reproduce_biaxial", "scene_variant", "compare_curves"]

SCENES = Path("scenes")
CASES = {"pure DEM": "biaxial-dem.toml", "two-scale smooth": "biaxial-two-scale-smooth.toml",
         "two-scale frictional": "biaxial-two-scale-frictional.toml"}

# The reduced version: 100-grain RVEs of a narrower grading (a 0.5-16 mm RVE needs ~400 grains
# to be at least 2.2 d_max wide), 1.4 % axial strain for the two-scale cases (before the peak,
# where Newton needs many cut steps: the full run goes through it), shorter relaxation.
QUICK = {
    "material.n_grains": 100, "material.d_min": 2.0e-3, "material.d_max": 8.0e-3,
    "output.vtk": False,
}
QUICK_DEM = {"loading.axial_strain": 0.02, "loading.strain_per_step": 1.0e-7}
QUICK_TWO = {"solver.dem.fixed_steps": 1000, "macro.displacements.2.uy": -0.0014,
             "solver.macro.initial_increment": 1.0 / 7, "solver.macro.max_increment": 1.0 / 7,
             "solver.macro.tolerance": 1e-2, "solver.macro.max_iterations": 8}

# Guo & Zhao's FEMxDEM settings: 1e-3 axial strain per step, a fixed 100 DEM steps per RVE call
# (ΔF applied over 100 sub-steps, then 1 more step), the contact-network tangent, Newton tolerance
# 1e-2 on ‖du‖/‖u‖.
FEMXDEM = {"solver.dem.relaxation": "fixed", "solver.dem.substeps": 100, "solver.dem.fixed_steps": 1,
           "solver.macro.tangent": "contact-network",
           "solver.macro.norm": "displacement", "solver.macro.tolerance": 1e-2,
           "output.vtk": False, "output.acoustic_tensor": False}
FEMXDEM_STRAIN_PER_STEP = 1e-3


def _set(data: dict, dotted: str, value: Any) -> None:
    node: Any = data
    *head, last = dotted.split(".")
    for key in head:
        node = node[int(key)] if isinstance(node, list) else node.setdefault(key, {})
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def scene_variant(path: Path, overrides: dict[str, Any], name: str | None = None):
    """The scene at ``path`` with dotted-key ``overrides`` (validated like any scene)."""
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    for k, v in overrides.items():
        if k.startswith("loading.") and data.get("kind") != "dem":
            continue
        if (k.startswith("macro.") or k.startswith("solver.macro")) and data.get("kind") != "two-scale":
            continue
        _set(data, k, v)
    if name:
        data["name"] = name
    return parse_scene(data, str(path))


def compare_curves(ref: dict[str, list], other: dict[str, list]) -> dict[str, float]:
    """Largest |q − q_ref| and |ε_v − ε_v,ref| over the common strain range, relative to the ref peak."""
    e_r, q_r, v_r = (np.asarray(ref[k], dtype=float) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain"))
    e_o, q_o, v_o = (np.asarray(other[k], dtype=float) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain"))
    order = np.argsort(e_r)
    e_r, q_r, v_r = e_r[order], q_r[order], v_r[order]
    m = (e_o >= e_r[0]) & (e_o <= e_r[-1]) & (e_o > 0)
    dq = np.abs(q_o[m] - np.interp(e_o[m], e_r, q_r))
    dv = np.abs(v_o[m] - np.interp(e_o[m], e_r, v_r))
    peak = float(q_r.max())
    i_pk = int(np.argmax(q_r))
    pre = e_o[m] <= e_r[i_pk]
    return {"max_dq_over_peak": float(dq.max() / peak) if dq.size else float("nan"),
            "max_dq_over_peak_prepeak": float(dq[pre].max() / peak) if np.any(pre) else float("nan"),
            "rms_dq_over_peak": float(np.sqrt(np.mean(dq ** 2)) / peak) if dq.size else float("nan"),
            "max_dev_abs": float(dv.max()) if dv.size else float("nan"), "points": int(m.sum())}


def _features(c: dict[str, list]) -> dict[str, float]:
    e, q, v = (np.asarray(c[k], dtype=float) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain"))
    i = int(np.argmax(q))
    j = int(np.argmax(v))
    return {"peak_q": float(q[i]), "strain_at_peak": float(e[i]), "max_contraction": float(v[j]),
            "strain_at_max_contraction": float(e[j]), "final_volumetric_strain": float(v[-1]),
            "softening": float((q[i] - q[-1]) / q[i]) if q[i] > 0 else 0.0}


def reproduce_biaxial(quick: bool = False, out_root: Path | None = None, workers: int = -1,
                      figures_dir: Path | None = None, results_dir: Path = Path("bench/results")) -> dict[str, Any]:
    """Run the three cases and the speed case; returns the study (also written as JSON)."""
    tag = "quick" if quick else "full"
    out_root = Path(out_root or Path("out") / f"reproduce-biaxial-{tag}")
    out_root.mkdir(parents=True, exist_ok=True)
    runs: dict[str, Any] = {}
    curves: dict[str, dict] = {}
    for label, fname in CASES.items():
        over = dict(QUICK, **QUICK_DEM, **QUICK_TWO) if quick else {}
        scene = scene_variant(SCENES / fname, over)
        out = out_root / fname.removesuffix(".toml")
        t0 = time.perf_counter()
        summary = execute(scene, out, workers=0 if scene.kind == "dem" else workers, scene_path=SCENES / fname)
        wall = time.perf_counter() - t0
        res = json.loads((out / "results.json").read_text())
        curves[label] = res["curve"]
        steps = res.get("steps") or []
        runs[label] = {"out": str(out), "wall_time_s": wall, "core_seconds": summary.get("core_seconds"),
                       "completed": summary.get("completed", True), "stop": summary.get("stop"),
                       "macro_steps": len(steps), "features": _features(res["curve"]),
                       "newton_iterations": [s["newton_iterations"] for s in steps],
                       "step_size": [s["increment"] for s in steps],
                       "wall_time_per_step_s": [s["wall_time_s"] for s in steps],
                       "acoustic_min": [s.get("acoustic_min") for s in steps],
                       "cost_total": {k: float(sum((s.get("cost") or {}).get(k, 0.0) for s in steps))
                                      for k in ("dem_s", "transport_s", "store_s", "fe_s", "idle_s")},
                       "fe_fraction": summary.get("fe_fraction")}
    # the speed case: FEMxDEM's settings on the smooth test
    over = dict(FEMXDEM, **(dict(QUICK, **{"macro.displacements.2.uy": -0.0014}) if quick else {}))
    total = 0.014 if quick else 0.12
    over["solver.macro.initial_increment"] = over["solver.macro.max_increment"] = FEMXDEM_STRAIN_PER_STEP / total
    speed_scene = scene_variant(SCENES / CASES["two-scale smooth"], over, name="biaxial-two-scale-femxdem-settings")
    out = out_root / "speed-femxdem-settings"
    summary = execute(speed_scene, out, workers=workers)
    res = json.loads((out / "results.json").read_text())
    per_step = [s["wall_time_s"] for s in res["steps"]]
    runs["speed (FEMxDEM settings)"] = {"out": str(out), "macro_steps": len(per_step),
                                        "wall_time_per_step_s_median": float(np.median(per_step)) if per_step else None,
                                        "newton_iterations": [s["newton_iterations"] for s in res["steps"]],
                                        "workers": summary.get("workers"), "fe_fraction": summary.get("fe_fraction")}
    curves["two-scale smooth, FEMxDEM settings"] = res["curve"]

    smooth_vs_dem = compare_curves(curves["pure DEM"], curves["two-scale smooth"])
    fs, ff = runs["two-scale smooth"]["features"], runs["two-scale frictional"]["features"]
    checks = {
        "smooth_matches_dem_1pct": smooth_vs_dem["max_dq_over_peak"] < 0.01,
        "frictional_lower_peak": ff["peak_q"] < fs["peak_q"],
        "frictional_earlier_peak": ff["strain_at_peak"] <= fs["strain_at_peak"],
        "frictional_delayed_dilatancy": ff["strain_at_max_contraction"] >= fs["strain_at_max_contraction"],
    }
    date = _dt.date.today().isoformat()
    study = {"date": date, "quick": quick, "runs": runs, "curves": curves, "smooth_vs_dem": smooth_vs_dem,
             "checks": checks}
    results_dir.mkdir(parents=True, exist_ok=True)
    path = results_dir / f"biaxial-{date}{'-quick' if quick else ''}.json"
    write_json_atomic(path, study)
    from .plots import plot_comparison

    fig_dir = figures_dir or (out_root / "figures" if quick else Path("docs/figures"))
    figs = plot_comparison({k: v for k, v in curves.items() if "FEMxDEM" not in k}, fig_dir, stem="biaxial")
    study.update(results=str(path), figures=[str(p) for p in figs if p.suffix == ".png"])
    return study
