"""Case 1: post-peak softening of the smooth biaxial two-scale test under displacement control.

``scenes/biaxial-two-scale-smooth.toml`` (the paper's quarter specimen, lateral pressure σ0 =
100 kPa, the top displaced to 10 % axial strain) is read as the base and the solver settings are
overridden in code (:data:`SETTINGS`).  Full size: the scene's 2 x 2 Q8 mesh (16 Gauss points) and
400-disc RVEs; reduced (``quick``, the test): 100-disc RVEs of 2-8 mm as in
``reproduce_biaxial.QUICK`` on one Q8 element (4 Gauss points: the test is homogeneous, so one
element carries the same physics; its free dofs still allow the inhomogeneous modes that make the
peak hard), to 3.5 % axial strain (the peak is at ~2 %).  Both: 0.2 % axial strain per step
(the increments are set from the end strain), down to 1e-3 % before the run stops; the RVE
loading is pinned (300 fixed relaxation steps after the ΔF ramp at 1e-5 strain per DEM step),
whatever the scene file says.  The run goes through :func:`femdem_macro.runner.execute` in this
process (``workers=0``).  Must hold (criteria in tests/hard/criteria.py; the case only measures):

* the run reaches its end strain (10 %; reduced 3.5 %) (``completed``), nothing non-finite in
  the curve, the Gauss-point stresses or the residuals;
* every step converged on the residual criterion ‖R_f‖ ≤ tol · max(‖f_int‖, ‖f_ext‖) with
  tol = :data:`TOLERANCE`: recomputed here from the stored Gauss-point P of each step (f_int
  assembled again, f_ext the dead pressure load), independently of the driver's own test;
* the peak lies inside the run and the curve softens after it (q at the end < 0.95 of the peak);
* the load curve is continuous: :func:`femdem_studies.reproduce.biaxial.continuity` (no |Δq| >
  1.5 E0 Δε1) on the curve interpolated at the nominal step, every :data:`GRID` = 0.2 % of axial
  strain, and no single step drops q by more than 25 % of the peak.  The ratio per
  converged step is reported but not checked: after a cut the steps are down to 0.01 % and
  resolve the slip drops of the RVE's own sawtooth, which a step-wise slope bound calls jumps
  (the pure DEM reference, 400 discs, has a ratio of 2.6 between its output points and drops
  by 22.5 % of its peak in 0.1 % of strain);
* every cut attempt is recorded with its reason (``failed_attempts`` of the next step).

Reported (``margins``): Newton iterations per step over the whole run and through the peak (the
steps between 0.5 % axial strain before and 1 % after the peak): median and max (goal < 10; Guo &
Zhao's FEMxDEM needs 35-87 there), the iterations of the cut attempts, the cut reasons, the
tangent used and the acoustic (loss-of-ellipticity) record.
"""

from __future__ import annotations

import json
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from femdem_macro.fe.system import DiscreteSystem
from femdem_macro.runner import execute
from femdem_macro.scene_problem import build_conditions, build_mesh
from femdem_protocol.scene import parse_scene
from femdem_protocol.scene.dotted import set_dotted

from ..reproduce.biaxial import continuity
from .common import all_finite, result

__all__ = ["SETTINGS", "TOLERANCE", "scene_dict", "case_through_peak", "residual_check", "run_two_scale_case"]

TOLERANCE = 5.0e-3  # ‖R_f‖ / max(‖f_int‖, ‖f_ext‖): the biaxial scenes' own
# Solver settings of the case (over the scene's): the paper's forward-difference tangent (ε = 2e-5)
# once per step attempt, Broyden secant updates of the iteration matrix within the attempt, no
# contact-network fallback (see docs/stability.md, "Cases 1–2", for the measurements behind them).
SETTINGS = {
    # 4 RVEs of their own (the case tests Newton on them; the scene shares one mirror-pair history)
    "macro.material.mirror_pair": False,
    "macro.material.share_histories": False,
    "solver.macro.tangent": "forward",
    "solver.macro.epsilon": 2.0e-5,
    "solver.macro.tangent_update": "step",
    "solver.macro.secant": True,
    "solver.macro.fallback_tangent": False,
    "solver.macro.norm": "residual",
    "solver.macro.tolerance": TOLERANCE,
    # 15 iterations per attempt: with 10 the full run from the start stops at the peak (2.01 %:
    # residuals oscillating just above the tolerance in every cut attempt; docs/stability.md)
    "solver.macro.max_iterations": 15,
    "solver.macro.easy_iterations": 8,
    # a wild secant correction must not hand the RVEs a huge ΔF (its loading sub-steps, |ΔF| / 1e-5,
    # ran for minutes in the full run): 10 x the nominal step's axial strain
    "solver.macro.max_trial_strain": 0.02,
    "solver.dem.relaxation": "fixed",
    "solver.dem.fixed_steps": 300,
    "solver.dem.strain_per_step": 1.0e-5,
    "output.vtk": False,
    "output.figures": False,
}
STEP_STRAIN = (2.0e-3, 1.0e-5)  # axial strain per step: first and largest; smallest (then the run stops)
QUICK = {
    "material.n_grains": 100,
    "material.d_min": 2.0e-3,
    "material.d_max": 8.0e-3,
    "macro.mesh.nx": 1,
    "macro.mesh.ny": 1,
}
QUICK_STRAIN = 0.035  # the reduced run's end (the peak is at ~2 %); full: the scene's 10 %
GRID = 2.0e-3  # strain spacing of the resampled curve for the continuity check
# largest drop of q in one step, relative to the peak: the pure DEM reference (400 discs,
# bench/results/biaxial-2026-12-14.json) drops by 22.5 % of its peak between two output points
# 0.1 % of strain apart (a slip avalanche), so a drop up to 25 % is physics, a larger one a jump
# (the bound, MAX_DROP, is tests/hard/criteria.py's)
PEAK_WINDOW = (0.005, 0.01)  # axial strain before / after the peak counted as "through the peak"


def scene_dict(quick: bool = True, overrides: dict | None = None) -> dict:
    """The smooth biaxial scene with :data:`SETTINGS` (and, ``quick``, the reduced size) applied."""
    root = Path(__file__).resolve().parents[4]
    d = tomllib.loads((root / "scenes" / "biaxial-two-scale-smooth.toml").read_text(encoding="utf-8"))
    d["name"] = "hard-through-peak" + ("-quick" if quick else "")
    for k, v in {**SETTINGS, **(QUICK if quick else {})}.items():
        set_dotted(d, k, v)
    if quick:
        set_dotted(d, "macro.displacements.2.uy", -QUICK_STRAIN * d["macro"]["mesh"]["height"])
    for k, v in (overrides or {}).items():
        set_dotted(d, k, v)
    # the same axial strain per step whatever the end strain (the increments are fractions of it)
    total = -d["macro"]["displacements"][2]["uy"] / d["macro"]["mesh"]["height"]
    sm = d["solver"]["macro"]
    for key, v in (
        ("initial_increment", STEP_STRAIN[0]),
        ("max_increment", STEP_STRAIN[0]),
        ("min_increment", STEP_STRAIN[1]),
    ):
        if f"solver.macro.{key}" not in (overrides or {}):
            sm[key] = v / total
    return d


def residual_check(scene, steps: list[dict]) -> list[dict]:
    """‖R_f‖ and the force scale max(‖f_int‖, ‖f_ext‖) of every step, from its stored Gauss P."""

    mesh = build_mesh(scene)
    bcs, loads = build_conditions(scene, mesh)
    system = DiscreteSystem(mesh, bcs, loads, 2 if scene.macro.quadrature == "2x2" else 3, 1.0)
    f = system.partition.free
    u0 = np.zeros(system.assembler.n_dof)
    out = []
    for s in steps:
        P = np.asarray(s["gauss"]["P"], dtype=float)
        fi = system.internal_force(P)
        fe = system.external_force(u0, s["t"])  # dead pressure load (not a follower): independent of u
        ref = max(np.linalg.norm(fi), np.linalg.norm(fe))
        out.append(
            {
                "step": s["step"],
                "residual_N": float(np.linalg.norm((fi - fe)[f])),
                "scale_N": float(ref),
                "recorded_N": float(s["residuals"][-1]),
            }
        )
    return out


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    return (
        {"median": float(np.median(x)), "max": float(x.max()), "mean": float(x.mean()), "n": int(x.size)}
        if x.size
        else {"median": None, "max": None, "mean": None, "n": 0}
    )


def run_two_scale_case(scene, out_dir=None, *, prefix: str, **execute_kw) -> dict:
    """Run ``scene`` with :func:`femdem_macro.runner.execute` (in ``out_dir``, else a temporary
    folder) and the facts every two-scale hard case records: nothing non-finite (curve, Gauss-point
    P, residuals), every cut attempt with its reason, and each step's residual recomputed by
    :func:`residual_check`. Returns ``summary, steps, curve, wall_s, failed`` (the cut attempts),
    ``residuals``, ``ratio`` (residual / force scale per step) and ``observed``."""

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        out = Path(out_dir) if out_dir is not None else Path(tmp) / "run"
        summary = execute(scene, out, **execute_kw)
        doc = json.loads((out / "results.json").read_text())
    return two_scale_case_facts(scene, summary, doc, time.perf_counter() - t0)


def two_scale_case_facts(scene, summary: dict, doc: dict, wall: float) -> dict:
    """The facts of :func:`run_two_scale_case` from a finished run's ``summary`` and ``results.json``
    document ``doc`` (e.g. of a run folder kept earlier), its wall time ``wall`` [s]."""
    steps, curve = doc["steps"], doc["curve"]
    failed = [a for s in steps for a in (s.get("failed_attempts") or [])]
    res = residual_check(scene, steps)
    ratio = np.array([r["residual_N"] / r["scale_N"] for r in res])
    observed = {
        "no_nan_inf": all_finite([curve, [s["gauss"]["P"] for s in steps], [s["residuals"] for s in steps]]),
        "cut_attempts_have_reasons": all(len(s.get("failed_attempts") or []) == s.get("cuts", 0) for s in steps)
        and all(a.get("reason") for a in failed),
    }
    return {
        "summary": summary,
        "steps": steps,
        "curve": curve,
        "wall_s": wall,
        "failed": failed,
        "residuals": res,
        "ratio": ratio,
        "observed": observed,
    }


def case_through_peak(
    quick: bool = True, overrides: dict | None = None, out_dir=None, workers: int = 0, resume: bool = False
) -> dict:
    """Run the case (reduced when ``quick``); ``overrides`` (dotted scene keys) change settings,
    ``out_dir`` keeps the run folder (default: a temporary one); ``workers`` and ``resume`` (go
    on from the last committed step of ``out_dir``) as in :func:`femdem_macro.runner.execute`
    (``workers=0``: in this process)."""

    scene = parse_scene(scene_dict(quick, overrides), source="hard through-peak")
    run = run_two_scale_case(scene, out_dir, prefix="femdem-hard-peak-", workers=workers, resume=resume)
    summary, steps, curve, wall, failed, res = (
        run[k] for k in ("summary", "steps", "curve", "wall_s", "failed", "residuals")
    )
    ratio = run["ratio"]
    tol = float(scene.solver.macro.tolerance)
    e = np.asarray(curve["axial_strain"], dtype=float)
    q = np.asarray(curve["deviatoric_stress"], dtype=float)
    i_pk = int(np.argmax(q))
    e_pk, q_pk = float(e[i_pk]), float(q[i_pk])
    e_end = float(e[-1]) if e.size else 0.0
    target = -float(scene.macro.displacements[2].uy) / float(scene.macro.mesh.height)
    its = np.array([s["newton_iterations"] for s in steps])
    e_steps = np.array([s["axial_strain"] for s in steps])
    window = (e_steps >= e_pk - PEAK_WINDOW[0]) & (e_steps <= e_pk + PEAK_WINDOW[1])
    cut_its = [a["iterations"] for a in failed]
    # every iteration of a step, its cut attempts included
    its_all = np.array(
        [s["newton_iterations"] + sum(a["iterations"] for a in (s.get("failed_attempts") or [])) for s in steps]
    )
    rec_err = max((abs(r["residual_N"] - r["recorded_N"]) / r["scale_N"] for r in res), default=np.nan)
    cont_steps = continuity(curve)  # per converged step: cut steps resolve the RVE's slip drops
    grid = np.append(np.arange(0.0, e_end, GRID), e_end) if e.size else np.zeros(0)
    order = np.argsort(e)
    cont = (
        continuity({"axial_strain": grid, "deviatoric_stress": np.interp(grid, e[order], q[order])})
        if e.size
        else {"continuous": False}
    )
    reasons: dict[str, int] = {}
    for a in failed:
        key = a["reason"].split(":")[0]
        reasons[key] = reasons.get(key, 0) + 1
    q_after = q[i_pk:]
    observed = {
        "completed_to_target_strain": bool(summary.get("completed")) and e_end >= target * (1 - 1e-6),
        **run["observed"],
        "load_curve_continuous": bool(cont["continuous"]),
    }
    first_loe = summary.get("loss_of_ellipticity") or {}
    margins = {
        "n_grains": scene.material.n_grains,
        "mesh": f"{scene.macro.mesh.nx}x{scene.macro.mesh.ny} {scene.macro.element}",
        "gauss_points": len(steps[0]["gauss"]["P"]) if steps else 0,
        "tangent": f"forward difference (paper eq. 6, eps {scene.solver.macro.epsilon:g}), once per step attempt; "
        "Broyden secant updates of the iteration matrix within the attempt"
        if scene.solver.macro.secant
        else f"{scene.solver.macro.tangent}",
        "fallback_tangent": scene.solver.macro.fallback_tangent,
        "settings": {k: v for k, v in {**SETTINGS, **(overrides or {})}.items() if k.startswith("solver")},
        "residual_tolerance": tol,
        "final_axial_strain": e_end,
        "target_axial_strain": target,
        "peak_q_Pa": q_pk,
        "strain_at_peak": e_pk,
        "peak_index": int(i_pk),
        "curve_points": int(len(q)),
        "final_q_Pa": float(q[-1]) if q.size else None,
        "softening": (q_pk - float(q[-1])) / q_pk if q.size else None,
        "steps": len(steps),
        "newton_iterations": _stats(its),
        "peak_window": [e_pk - PEAK_WINDOW[0], e_pk + PEAK_WINDOW[1]],
        "newton_iterations_through_peak": _stats(its[window]),
        "newton_iterations_with_cut_attempts_through_peak": _stats(its_all[window]),
        "steps_with_cuts": int(sum(1 for s in steps if s.get("cuts"))),
        "cut_attempts": len(failed),
        "cut_attempt_iterations": _stats(cut_its),
        "cut_reasons": reasons,
        "stop": summary.get("stop"),
        "residual_over_scale": _stats(ratio),
        "recorded_residual_error": rec_err,
        "continuity_on_grid": dict(cont, grid=GRID),
        "continuity_per_step": cont_steps,
        "max_q_drop_after_peak_Pa": float(np.max(-np.diff(q_after))) if q_after.size > 1 else 0.0,
        "loss_of_ellipticity_first": {
            k: first_loe.get(k) for k in ("step", "axial_strain", "gauss_point", "angle_deg")
        },
        "loss_of_ellipticity_steps": len(summary.get("loss_of_ellipticity_steps") or []),
        "rve_jobs": summary.get("rve_jobs"),
        "wall_s": wall,
    }
    return result(
        "through-peak",
        observed,
        margins,
        curve={k: curve[k] for k in ("axial_strain", "deviatoric_stress", "volumetric_strain")},
        per_step={
            "axial_strain": e_steps,
            "newton_iterations": its,
            "cuts": [s.get("cuts", 0) for s in steps],
            "increment": [s["increment"] for s in steps],
            "failed_attempts": {
                s["step"]: [
                    {"reason": a["reason"], "iterations": a["iterations"], "t_old": a["t_old"], "t_new": a["t_new"]}
                    for a in s["failed_attempts"]
                ]
                for s in steps
                if s.get("failed_attempts")
            },
        },
    )
