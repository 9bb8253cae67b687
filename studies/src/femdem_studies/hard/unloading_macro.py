"""Case 3, two-scale: unloading and reloading mid-test in the smooth biaxial two-scale test.

The scene of :mod:`.through_peak` (``scenes/biaxial-two-scale-smooth.toml`` with its
:data:`~.through_peak.SETTINGS`; reduced ``quick``: 100-disc RVEs of 2-8 mm on one Q8 element;
full: the scene's 2 x 2 Q8 mesh, 400 discs) with a load program that reverses the top
displacement: the axial strain ε1 goes 0 → :data:`STRAINS` = 1 % (loading, before the peak at
~2 %) → 0.5 % (unloading) → 1.5 % (reloading).  The program's pseudo-time is the accumulated
strain path in % (t = 1, 1.5, 2.5 at the kinks), every step 0.2 % of axial strain at most.  The
adaptive stepper (:func:`femdem_macro.fe.stepping.load_steps`) already ends steps exactly on the
program's breakpoints (the kinks); the case checks that a converged step ends on each kink.

Must hold (criteria in tests/hard/criteria.py; the case only measures):

* the run completes the program, nothing non-finite (curve, Gauss-point P, residuals);
* every step converged on the residual criterion (recomputed from the stored Gauss P with
  :func:`.through_peak.residual_check`), every cut attempt has its reason;
* the steps land on the program's kinks (t = 1 and 1.5);
* unloading is stiffer than loading: the unloading modulus dq/dε1 (secant over the unloading
  branch, from the reversal at 1 % to 0.5 %) exceeds 1.5 x the loading modulus just
  before the reversal (the slope of the last :data:`LOAD_WINDOW` of loading, least squares);
* no ratcheting beyond the physical one: on reloading, q at ε1 = 1 % (interpolated on the
  reloading branch) is within 5 % of q at the reversal point.

Reported: the moduli and their ratio, the first-step unloading modulus, the drift of q, the
Newton iterations of the steps next to each kink (the last step before it, the first after it).
"""

from __future__ import annotations

import numpy as np

from femdem_protocol.scene import parse_scene

from .common import result
from .through_peak import QUICK, SETTINGS, STEP_STRAIN, TOLERANCE, run_two_scale_case, scene_dict

__all__ = ["STRAINS", "case_unloading_macro", "program_points", "unloading_scene_dict"]

STRAINS = (0.01, 0.005, 0.015)  # axial strain at the reversal, at the end of unloading, at the end
LOAD_WINDOW = 0.004  # strain before the reversal over which the loading modulus is fitted


def program_points(strains=STRAINS) -> list[list[float]]:
    """Program points [[t, factor], ...]: t = accumulated strain path in %, factor = ε1 / max ε1."""
    e1, e2, e3 = strains
    top = max(strains)
    t1, t2 = 100 * e1, 100 * (e1 + (e1 - e2))
    t3 = t2 + 100 * (e3 - e2)
    return [[0.0, 0.0], [t1, e1 / top], [t2, e2 / top], [t3, e3 / top]]


def unloading_scene_dict(quick: bool = True) -> dict:
    """The scene of :func:`.through_peak.scene_dict` with the load/unload/reload program and steps of
    :data:`~.through_peak.STEP_STRAIN` (0.2 % of axial strain, down to 1e-3 %) along the strain path."""
    pts = program_points()
    t_end = pts[-1][0]
    d = scene_dict(
        quick,
        {
            "macro.program.points": pts,
            "macro.displacements.2.uy": -max(STRAINS) * 0.1,  # m: the scene's height is 0.1 m
            # increments relative to t_end (t is the strain path in %): 0.2 % per step, down to 1e-3 %
            "solver.macro.initial_increment": 100 * STEP_STRAIN[0] / t_end,
            "solver.macro.max_increment": 100 * STEP_STRAIN[0] / t_end,
            "solver.macro.min_increment": 100 * STEP_STRAIN[1] / t_end,
        },
    )
    d["name"] = "hard-unloading-macro" + ("-quick" if quick else "")
    if abs(d["macro"]["mesh"]["height"] - 0.1) > 1e-12:
        raise ValueError("macro.mesh.height: the case assumes the scene's 0.1 m")
    return d


def _slope(x, y) -> float:
    return float(np.polyfit(x, y, 1)[0]) if len(x) >= 2 else float("nan")


def case_unloading_macro(quick: bool = True, out_dir=None) -> dict:
    """Run the case (reduced when ``quick``); ``out_dir`` keeps the run folder (default: temporary)."""

    scene = parse_scene(unloading_scene_dict(quick), source="hard unloading-macro")
    pts = program_points()
    run = run_two_scale_case(scene, out_dir, prefix="femdem-hard-unload-", workers=0)
    summary, steps, curve, wall, failed, ratio = (
        run[k] for k in ("summary", "steps", "curve", "wall_s", "failed", "ratio")
    )
    # the steps' own t, ε1, q, with the state before the first step in front (q from the curve when
    # it holds that point, else NaN: the loading fit skips it)
    qc = np.asarray(curve["deviatoric_stress"], dtype=float)
    q0 = float(qc[0]) if qc.size == len(steps) + 1 else float("nan")
    ts = np.array([0.0] + [s["t"] for s in steps])
    e = np.array([0.0] + [s["axial_strain"] for s in steps])
    q = np.array([q0] + [s["deviatoric_stress"] for s in steps])
    t_rev, t_unl, t_end = pts[1][0], pts[2][0], pts[3][0]
    tiny = 1e-9 * t_end
    landed = {f"t={k[0]:g}": bool(np.any(np.abs(ts - k[0]) < tiny)) for k in pts[1:]}
    i_rev = int(np.argmin(np.abs(ts - t_rev)))
    i_unl = int(np.argmin(np.abs(ts - t_unl)))
    e_rev, q_rev = float(e[i_rev]), float(q[i_rev])
    # loading modulus just before the reversal: least squares over the last LOAD_WINDOW of strain
    load = np.arange(0, i_rev + 1)
    load = load[(e[load] >= e_rev - LOAD_WINDOW - 1e-12) & ~np.isnan(q[load])]
    k_load = _slope(e[load], q[load])
    # unloading branch: from the reversal to the end of unloading
    k_unload = (q_rev - float(q[i_unl])) / (e_rev - float(e[i_unl])) if i_unl > i_rev else float("nan")
    k_unload_first = (q_rev - float(q[i_rev + 1])) / (e_rev - float(e[i_rev + 1])) if i_unl > i_rev else float("nan")
    # reloading: q where ε1 passes ε_rev again
    rel = np.arange(i_unl, len(e))
    q_pass = float(np.interp(e_rev, e[rel], q[rel])) if rel.size >= 2 and e[rel].max() >= e_rev else float("nan")
    drift = (q_pass - q_rev) / q_rev
    target = STRAINS[2]

    def near(i):  # iterations of the step ending at index i and of the one after it
        return {
            "before": steps[i - 1]["newton_iterations"] if 1 <= i <= len(steps) else None,
            "after": steps[i]["newton_iterations"] if i < len(steps) else None,
            "after_cut_attempts": len(steps[i].get("failed_attempts") or []) if i < len(steps) else None,
        }

    observed = {
        "completed_program": bool(summary.get("completed"))
        and abs(float(ts[-1]) - t_end) < tiny
        and float(e[-1]) >= target * (1 - 1e-6),
        **run["observed"],
        "steps_land_on_program_kinks": all(landed.values()),
    }
    margins = {
        "n_grains": scene.material.n_grains,
        "mesh": f"{scene.macro.mesh.nx}x{scene.macro.mesh.ny} {scene.macro.element}",
        "program_points": pts,
        "strains": list(STRAINS),
        "step_strain": STEP_STRAIN[0],
        "settings": {k: v for k, v in {**SETTINGS, **(QUICK if quick else {})}.items() if not k.startswith("output")},
        "residual_tolerance": TOLERANCE,
        "residual_over_scale_max": float(ratio.max()) if ratio.size else None,
        "kinks_landed": landed,
        "strain_at_reversal": e_rev,
        "q_at_reversal_Pa": q_rev,
        "q_initial_Pa": q0,
        "strain_end_of_unloading": float(e[i_unl]),
        "q_end_of_unloading_Pa": float(q[i_unl]),
        "loading_modulus_Pa": k_load,
        "loading_window": LOAD_WINDOW,
        "unloading_modulus_branch_Pa": k_unload,
        "unloading_modulus_first_step_Pa": k_unload_first,
        "ratio_branch": k_unload / k_load if k_load else None,
        "ratio_first_step": k_unload_first / k_load if k_load else None,
        "q_reload_at_reversal_strain_Pa": q_pass,
        "drift": drift,
        "final_axial_strain": float(e[-1]),
        "final_q_Pa": float(q[-1]),
        "newton_iterations_at_reversal": near(i_rev),
        "newton_iterations_at_reloading": near(i_unl),
        "newton_iterations": {
            "median": float(np.median([s["newton_iterations"] for s in steps])),
            "max": int(max(s["newton_iterations"] for s in steps)),
        }
        if steps
        else {},
        "steps": len(steps),
        "cut_attempts": len(failed),
        "cut_reasons": sorted({a["reason"].split(":")[0] for a in failed}),
        "stop": summary.get("stop"),
        "rve_jobs": summary.get("rve_jobs"),
        "wall_s": wall,
    }
    return result(
        "unloading-macro",
        observed,
        margins,
        per_step={
            "t": ts[1:],
            "axial_strain": e[1:],
            "deviatoric_stress": q[1:],
            "newton_iterations": [s["newton_iterations"] for s in steps],
            "cuts": [s.get("cuts", 0) for s in steps],
        },
    )
