"""The paper's biaxial compression test (§3, Fig. 2): pure DEM against two-scale, smooth and
frictional platen, plus the runs at the settings common in the field (Guo & Zhao's FEMxDEM).

``reproduce_biaxial(quick)`` runs the scenes in ``scenes/`` (``--quick``: reduced RVEs and strain,
what the test suite runs), compares the curves and writes

* ``<results_dir>/biaxial-<date>[-quick].json`` (default the output folder ``out_root``): curves,
  measured differences, per step Newton iterations, step size, cut attempts with their reasons,
  acoustic minimum, time breakdown;
* ``<figures_dir>/biaxial-q.png`` (σ1 − σ3 against ε1, paper Fig. 2a) and
  ``<figures_dir>/biaxial-volumetric.png`` (ε_v against ε1, Fig. 2b), three curves each (default
  ``out_root/figures``; ``femdem reproduce biaxial --docs``: ``docs/figures``; quick runs also
  ``biaxial-platens-q.png`` / ``-volumetric.png`` of the platens pair).

Cases (labels of ``runs`` and ``curves``):

* ``pure DEM``, ``two-scale smooth``, ``two-scale frictional``: the paper's three curves. The
  two-scale ones use the paper's perturbation tangent (ε = 2e-5, eq. 6).
* ``pure DEM, zero shear strain``: the pure DEM scene with ``loading.shear = "strain"`` (F_xy =
  F_yx = 0 instead of σ_xy = 0), the shear condition the quarter's symmetry imposes on the smooth case.
* ``smooth, FEMxDEM settings`` (and in the quick version also ``frictional, FEMxDEM settings``):
  1e-3 axial strain per macro step, 100 DEM steps per RVE call, contact-network tangent, Newton
  tolerance 1e-2 on ‖du‖/‖u‖; its median wall time per step is the speed figure. The quick
  version runs these through the peak (the forward-tangent quick runs stop before it).
* quick only, ``smooth, 400 grains`` and ``frictional, 400 grains``: the platens pair through the
  peak on the scenes' 400-disc RVEs (``PLATENS``; the 100-grain RVEs do not resolve the
  frictional-vs-smooth difference), for the paper's claim.
* full only, ``cost: + perturbation tangent`` and ``cost: + relaxation``: a few steps at FEMxDEM's
  settings with one ingredient of the paper's settings added, for the per-step cost of each.

Measures (compression positive): q = σ1 − σ3 against ε1, ε_v against ε1. "smooth ≡ DEM" is the
largest |q_two-scale − q_DEM| over the common strain range divided by the DEM peak (``smooth_vs_dem``;
against the zero-shear-strain DEM curve in its ``zero_shear_strain`` entry); "frictional"
is compared to "smooth" (``compare_platens``) by peak value, strain at peak and the delayed
dilatancy: the mean of ε_v,frictional − ε_v,smooth from the smooth case's maximum contraction to
the frictional peak (> 0: the frictional specimen is less dilated), over the smooth case's maximum
contraction. "Continuous" means no step whose |Δq| exceeds 1.5 × the initial loading modulus × Δε1
(the steepest slope a curve without a jump can have: the response only softens).

The study measures and records; it judges nothing: what must hold, with its thresholds (smooth ≡
DEM within 1 %, the platens claim's margins, Newton iterations, continuous curves), is in the
tests (``tests/macro/biaxial_criteria.py``).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from femdem_macro.run_record import write_study_json
from femdem_macro.runner import execute
from femdem_macro.rve_setup import run_id_of
from femdem_protocol import progress
from femdem_protocol.keys import snapshot_key
from femdem_protocol.scene import Scene, parse_scene, scene_hash
from femdem_protocol.scene.dotted import set_dotted
from femdem_protocol.store import open_store
from femdem_rve.from_scene import params_from_scene
from femdem_rve.job import run_job
from femdem_rve.snapshot import decode

__all__ = [
    "reproduce_biaxial",
    "scene_variant",
    "compare_curves",
    "compare_platens",
    "continuity",
    "plot_biaxial",
]

SCENES = Path("scenes")
CASES = {
    "pure DEM": "biaxial-dem.toml",
    "two-scale smooth": "biaxial-two-scale-smooth.toml",
    "two-scale frictional": "biaxial-two-scale-frictional.toml",
}
# The second DEM reference: the pure DEM scene with the shear *strain* held at zero instead of the
# shear stress (``loading.shear = "strain"``), the boundary conditions the quarter's symmetry
# imposes on the smooth case (which cannot shear homogeneously).
DEM_ZERO_SHEAR_STRAIN = "pure DEM, zero shear strain"

# The reduced version: 100-grain RVEs of a narrower grading (a 0.5-16 mm RVE needs ~400 grains
# to be at least 2.2 d_max wide); the forward-tangent two-scale cases to 1.4 % axial strain (before
# the peak), the FEMxDEM-settings pair through it to 3 %. The DEM curve is recorded every 0.025 %
# (recording does not change the trajectory): the smooth-vs-DEM difference interpolates it, and at
# the default 0.1 % (with every 0.5 % point missing at the run's segment ends) the chord alone is
# off by ~0.5 % of the peak. The two-scale RVEs are loaded as in the scenes: ΔF at 1e-6 strain per
# DEM step, then 500 fixed steps (at 1e-5 per step the smooth curve lay 5.3 % of the peak below the
# DEM one: docs/validation.md).
QUICK = {
    "material.n_grains": 100,
    "material.d_min": 2.0e-3,
    "material.d_max": 8.0e-3,
    "output.vtk": False,
}
QUICK_DEM = {"loading.axial_strain": 0.03, "loading.strain_per_step": 1.0e-7, "loading.record_every": 2.5e-4}
QUICK_TWO = {
    "solver.dem.strain_per_step": 1.0e-6,
    "solver.dem.fixed_steps": 500,
    "macro.displacements.2.uy": -0.0014,
    "solver.macro.initial_increment": 1.0 / 7,
    "solver.macro.max_increment": 1.0 / 7,
}
QUICK_PEAK_STRAIN = 0.03
# The quick version's platens pair (the paper's frictional-vs-smooth claim): at 100 or 200 grains of
# 2-8 mm the frictional peak is neither lower nor earlier (inside the RVE's noise), at the scenes'
# 400 discs of 0.5-16 mm it is, as at full size (docs/validation.md). So this pair runs the scenes'
# RVEs with a cheaper loading, ΔF at 3e-6 strain per DEM step and 200 fixed steps, and a Newton
# tolerance of 1 % (at 0.5 % the frictional run stops at its peak), in 0.2 % steps through each
# case's peak: the smooth case to 2.8 %, the frictional one to 2.4 %.
PLATENS = {"smooth, 400 grains": "two-scale smooth", "frictional, 400 grains": "two-scale frictional"}
QUICK_PLATENS = {
    "solver.dem.strain_per_step": 3.0e-6,
    "solver.dem.fixed_steps": 200,
    "solver.macro.tolerance": 1.0e-2,
    "output.vtk": False,
}
QUICK_PLATENS_STRAIN = {"two-scale smooth": 0.028, "two-scale frictional": 0.024}

# Guo & Zhao's FEMxDEM settings: 1e-3 axial strain per step, a fixed 100 DEM steps per RVE call
# (ΔF applied over 100 sub-steps, then 1 more step), the contact-network tangent, Newton tolerance
# 1e-2 on ‖du‖/‖u‖.
FEMXDEM = {
    "solver.dem.relaxation": "fixed",
    "solver.dem.substeps": 100,
    "solver.dem.fixed_steps": 1,
    "solver.macro.tangent": "contact-network",
    "solver.macro.norm": "displacement",
    "solver.macro.tolerance": 1e-2,
    "solver.macro.min_increment": 1e-4,
    # FEMxDEM's plain Newton, not the scenes' secant updates (issue 21); as the scenes had it before
    "solver.macro.secant": False,
    "solver.macro.max_iterations": 10,
    "solver.macro.easy_iterations": 6,
    "output.vtk": False,
    "output.acoustic_tensor": False,
    # 16 RVEs of their own, as FEMxDEM runs them (the smooth scene shares one mirror-pair history)
    "macro.material.mirror_pair": False,
    "macro.material.share_histories": False,
}
FEMXDEM_STRAIN_PER_STEP = 1e-3
# one ingredient of the paper's settings added to FEMxDEM's, for its cost per step (full run only)
COST_STEPS = 5
COST_VARIANTS = {
    "cost: + perturbation tangent": {"solver.macro.tangent": "forward", "solver.macro.tangent_update": "step"},
    "cost: + relaxation": {"solver.dem.fixed_steps": 2000},
}


def scene_variant(path: Path, overrides: dict[str, Any], name: str | None = None):
    """The scene at ``path`` with dotted-key ``overrides`` (validated like any scene)."""
    data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    for k, v in overrides.items():
        if k.startswith("loading.") and data.get("kind") != "dem":
            continue
        if (k.startswith("macro.") or k.startswith("solver.macro")) and data.get("kind") != "two-scale":
            continue
        set_dotted(data, k, v)
    if name:
        data["name"] = name
    return parse_scene(data, str(path))


def compare_curves(ref: dict[str, list], other: dict[str, list]) -> dict[str, float]:
    """Largest |q − q_ref| and |ε_v − ε_v,ref| over the common strain range, relative to the ref peak."""
    e_r, q_r, v_r = (
        np.asarray(ref[k], dtype=float) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain")
    )
    e_o, q_o, v_o = (
        np.asarray(other[k], dtype=float) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain")
    )
    order = np.argsort(e_r)
    e_r, q_r, v_r = e_r[order], q_r[order], v_r[order]
    m = (e_o >= e_r[0]) & (e_o <= e_r[-1]) & (e_o > 0)
    dq = np.abs(q_o[m] - np.interp(e_o[m], e_r, q_r))
    dv = np.abs(v_o[m] - np.interp(e_o[m], e_r, v_r))
    peak = float(q_r.max())
    i_pk = int(np.argmax(q_r))
    pre = e_o[m] <= e_r[i_pk]
    return {
        "max_dq_over_peak": float(dq.max() / peak) if dq.size else float("nan"),
        "max_dq_over_peak_prepeak": float(dq[pre].max() / peak) if np.any(pre) else float("nan"),
        "rms_dq_over_peak": float(np.sqrt(np.mean(dq**2)) / peak) if dq.size else float("nan"),
        "max_dev_abs": float(dv.max()) if dv.size else float("nan"),
        "points": int(m.sum()),
        "strain_range": [float(e_o[m].min()), float(e_o[m].max())] if m.any() else None,
    }


def continuity(curve: dict[str, list], n_initial: int = 3, factor: float = 1.5) -> dict[str, float]:
    """Jump test of a load curve: the largest |Δq| / (E0 Δε1) over the steps, E0 the largest slope
    of the first ``n_initial`` steps (the loading modulus; a softening response never exceeds it);
    ``continuous`` when it is at most ``factor``."""
    e = np.asarray(curve["axial_strain"], dtype=float)
    q = np.asarray(curve["deviatoric_stress"], dtype=float)
    de, dq = np.diff(e), np.diff(q)
    ok = de > 0
    if ok.sum() < n_initial + 1:
        return {"max_jump_ratio": float("nan"), "continuous": False, "E0": float("nan")}
    E0 = float(np.max(np.abs(dq[ok][:n_initial]) / de[ok][:n_initial]))
    ratio = np.abs(dq[ok]) / (E0 * de[ok])
    k = int(np.argmax(ratio))
    return {
        "max_jump_ratio": float(ratio[k]),
        "at_axial_strain": float(e[1:][ok][k]),
        "E0": E0,
        "continuous": bool(ratio[k] <= factor),
    }


def compare_platens(smooth: dict[str, list], frictional: dict[str, list], n: int = 201) -> dict[str, Any]:
    """The frictional platen's curve against the smooth one's (the paper: "lower and earlier peak
    stress and delayed dilatancy").

    ``peak_ratio`` = q_peak,frictional / q_peak,smooth; ``strain_at_peak`` [smooth, frictional];
    ``peak_inside_run``: the curve falls after its maximum (the run went through the peak).
    Delayed dilatancy, ``dilatancy_lag``: the mean of ε_v,frictional − ε_v,smooth (contraction
    positive: > 0 means the frictional specimen is less dilated) over the axial strains from the
    smooth case's maximum contraction (where it starts to dilate) to the frictional peak, on ``n``
    equally spaced strains (linear interpolation); ``dilatancy_lag_rel`` is it over the smooth case's
    maximum contraction. Also reported, not used by the tests' criteria: the least difference over that
    range, each case's maximum contraction and its strain, and the strain at which ε_v comes back
    to zero (the initial volume; None if it does not within the run)."""
    (e_s, q_s, v_s), (e_f, q_f, v_f) = (
        [np.asarray(c[k], dtype=float) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain")]
        for c in (smooth, frictional)
    )

    def back_to_zero(e, v):
        j = int(np.argmax(v))
        k = np.nonzero((v[j:-1] >= 0.0) & (v[j + 1 :] < 0.0))[0]
        if not k.size:
            return None
        i = j + int(k[0])
        return float(e[i] + (e[i + 1] - e[i]) * v[i] / (v[i] - v[i + 1]))

    fs, ff = _features(smooth), _features(frictional)
    a, b = fs["strain_at_max_contraction"], ff["strain_at_peak"]
    lag = lag_min = float("nan")
    if b > a:
        grid = np.linspace(a, b, n)
        d = np.interp(grid, e_f, v_f) - np.interp(grid, e_s, v_s)
        lag, lag_min = float(np.mean(d)), float(d.min())
    return {
        "peak_q": [fs["peak_q"], ff["peak_q"]],
        "peak_ratio": ff["peak_q"] / fs["peak_q"],
        "strain_at_peak": [fs["strain_at_peak"], b],
        "peak_inside_run": [bool(int(np.argmax(q)) < len(q) - 1) for q in (q_s, q_f)],
        "max_contraction": [fs["max_contraction"], ff["max_contraction"]],
        "strain_at_max_contraction": [a, ff["strain_at_max_contraction"]],
        "strain_back_to_initial_volume": [back_to_zero(e_s, v_s), back_to_zero(e_f, v_f)],
        "dilatancy_window": [a, b],
        "dilatancy_lag": lag,
        "dilatancy_lag_rel": lag / fs["max_contraction"] if fs["max_contraction"] > 0 else float("nan"),
        "dilatancy_lag_min": lag_min,
    }


def _features(c: dict[str, list]) -> dict[str, float]:
    e, q, v = (np.asarray(c[k], dtype=float) for k in ("axial_strain", "deviatoric_stress", "volumetric_strain"))
    i = int(np.argmax(q))
    j = int(np.argmax(v))
    return {
        "peak_q": float(q[i]),
        "strain_at_peak": float(e[i]),
        "max_contraction": float(v[j]),
        "strain_at_max_contraction": float(e[j]),
        "final_volumetric_strain": float(v[-1]),
        "final_axial_strain": float(e[-1]),
        "softening": float((q[i] - q[-1]) / q[i]) if q[i] > 0 else 0.0,
    }


def _load() -> dict[str, Any]:
    try:
        la = os.getloadavg()
        return {"loadavg_1_5_15": [round(x, 2) for x in la], "cpus": os.cpu_count()}
    except OSError:
        return {}


def _run(label: str, scene, out: Path, workers: int, scene_path: Path, reuse: bool = False) -> tuple[dict, dict]:
    """Run one case (``reuse``: take a completed earlier run of the same scene from ``out``); returns
    (record for the study, its curve)."""
    log: list[str] = []
    done = out / "results.json"
    if reuse and done.exists() and (out / "manifest.json").exists():
        old = json.loads(done.read_text())
        man = json.loads((out / "manifest.json").read_text())
        same = man.get("scene_hash") == scene_hash(scene)
        if (same or reuse == "partial") and (old.get("summary", {}).get("completed", True) or reuse == "partial"):
            wall = (man.get("summary") or {}).get("wall_time_s") or old["summary"].get("wall_time_s")
            rec, curve = _record(scene, out, old, old["summary"], float(wall or float("nan")), {}, {}, [], reused=True)
            rec["scene_as_run"] = "same" if same else "differs (resumed with other settings: see docs)"
            return rec, curve
    if reuse == "partial" and not done.exists() and (out / "progress.json").exists():
        # a run stopped before its end (e.g. by a deadline): its converged steps so far
        prog = json.loads((out / "progress.json").read_text())
        steps = prog["steps"]
        first = next((s for s in steps if s.get("loss_of_ellipticity")), None)
        summary = {
            "completed": False,
            "stop": {
                "completed": False,
                "reason": "stopped before the end (partial run)",
                "t": steps[-1]["t"] if steps else 0.0,
            },
            "core_seconds": None,
            "workers": 2,
            "fe_fraction": None,
            "loss_of_ellipticity": None
            if first is None
            else {
                "step": first["step"],
                "gauss_point": first["acoustic_min_gauss_point"],
                "angle_deg": first["acoustic_angle_deg"][first["acoustic_min_gauss_point"]],
                "axial_strain": first["axial_strain"],
                "acoustic_min": first["acoustic_min"],
                "message": first.get("message"),
            },
            "loss_of_ellipticity_steps": [s["step"] for s in steps if s.get("loss_of_ellipticity")],
        }
        wall = float(sum(s["wall_time_s"] for s in steps))
        return _record(scene, out, {"curve": prog["curve"], "steps": steps}, summary, wall, {}, {}, [], reused=True)

    bar = progress.current()

    def on_event(ev: dict) -> None:
        if ev.get("type") == "log":
            log.append(str(ev.get("message")))
        if bar is not None:
            bar.on_event(ev)

    load0 = _load()
    t0 = time.perf_counter()
    summary = execute(
        scene, out, workers=0 if scene.kind == "dem" else workers, scene_path=scene_path, on_event=on_event
    )
    wall = time.perf_counter() - t0
    res = json.loads((out / "results.json").read_text())
    progress.advance(info=label)
    return _record(scene, out, res, summary, wall, load0, _load(), log)


def _record(
    scene, out: Path, res: dict, summary: dict, wall: float, load0: dict, load1: dict, log: list, reused: bool = False
) -> tuple[dict, dict]:
    steps = res.get("steps") or []
    if reused:  # the log of a reused run: the messages its steps carry
        log = [s["message"] for s in steps if s.get("message")]
    rec: dict[str, Any] = {
        "out": str(out),
        "wall_time_s": wall,
        "core_seconds": summary.get("core_seconds"),
        "load_before": load0,
        "load_after": load1,
        "reused": reused,
        "completed": summary.get("completed", True),
        "stop": summary.get("stop"),
        "features": _features(res["curve"]),
        "continuity": continuity(res["curve"]),
        "log": log,
    }
    if scene.kind == "two-scale":
        per_step = [s["wall_time_s"] for s in steps]
        rec.update(
            {
                "macro_steps": len(steps),
                "workers": summary.get("workers"),
                "newton_iterations": [s["newton_iterations"] for s in steps],
                "cuts": [s.get("cuts", 0) for s in steps],
                "failed_attempts": {s["step"]: s["failed_attempts"] for s in steps if s.get("failed_attempts")},
                "step_size": [s["increment"] for s in steps],
                "axial_strain": [s["axial_strain"] for s in steps],
                "wall_time_per_step_s": per_step,
                "wall_time_per_step_s_median": float(np.median(per_step)) if per_step else None,
                # of each step's wall, the wait for the durability work of earlier steps (run_two_scale)
                "write_wait_per_step_s": [s.get("write_wait_s") for s in steps],
                "rve_jobs_per_step": [s.get("rve_jobs") for s in steps],
                "acoustic_min": [s.get("acoustic_min") for s in steps],
                "loss_of_ellipticity": summary.get("loss_of_ellipticity"),
                "loss_of_ellipticity_steps": summary.get("loss_of_ellipticity_steps"),
                "cost_per_step": [s.get("cost") for s in steps],
                "cost_total": {
                    k: float(sum((s.get("cost") or {}).get(k, 0.0) for s in steps))
                    for k in ("dem_s", "transport_s", "store_s", "fe_s", "idle_s")
                },
                "fe_fraction": summary.get("fe_fraction"),
                "max_newton_iterations": max((s["newton_iterations"] for s in steps), default=0),
                "total_cuts": int(sum(s.get("cuts", 0) for s in steps)),
            }
        )
    else:
        rec["macro_steps"] = 0
    return rec, res["curve"]


def _cost_model(runs: dict[str, Any], job_ms: dict[str, float] | None) -> dict[str, Any] | None:
    """CPU-seconds per macro step of each setting from the jobs the runs made (median per step) and
    the measured CPU price of a job; divided by 2 it is the wall time 2 idle workers would need."""
    if not job_ms or "smooth, FEMxDEM settings" not in runs or "two-scale smooth" not in runs:
        return None
    n_femx = float(np.median(runs["smooth, FEMxDEM settings"]["rve_jobs_per_step"]))
    its = n_femx / 16.0
    femx = n_femx * job_ms["femxdem_base"] / 1e3
    # the paper's tangent on FEMxDEM's settings: +64 perturbed runs in the first iteration of a step
    pert = femx + 64 * job_ms["femxdem_perturbed"] / 1e3
    relax = n_femx * job_ms["femxdem_relaxed_base"] / 1e3
    n_paper = float(np.median(runs["two-scale smooth"]["rve_jobs_per_step"]))
    paper = (16 * job_ms["paper_base"] + (n_paper - 16) * job_ms["paper_perturbed"]) / 1e3
    return {
        "newton_iterations_femxdem_median": its,
        "jobs_per_step": {"femxdem": n_femx, "paper": n_paper},
        "cpu_s_per_step": {
            "FEMxDEM settings": femx,
            "+ perturbation tangent (once per step)": pert,
            "+ relaxation (2000 fixed DEM steps)": relax,
            "paper settings (smooth run, per step)": paper,
        },
        "ideal_wall_s_per_step_2_workers": {"FEMxDEM settings": femx / 2, "paper settings": paper / 2},
    }


def _femxdem_over(total_strain: float, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    over = dict(FEMXDEM, **(extra or {}))
    over["macro.displacements.2.uy"] = -0.1 * total_strain  # the quarter is 0.1 m high
    over["solver.macro.initial_increment"] = over["solver.macro.max_increment"] = FEMXDEM_STRAIN_PER_STEP / total_strain
    return over


def job_cpu_costs(snapshot: bytes, repeats: int = 5) -> dict[str, float]:
    """CPU time [ms] of one RVE job of each kind on ``snapshot`` (median of ``repeats``; process
    time, so a busy machine does not inflate it): the per-job prices of the cost comparison."""

    state = decode(snapshot)
    smooth = SCENES / CASES["two-scale smooth"]
    p_femx = params_from_scene(scene_variant(smooth, dict(FEMXDEM)))
    p_relax = params_from_scene(scene_variant(smooth, dict(FEMXDEM, **COST_VARIANTS["cost: + relaxation"])))
    p_paper = params_from_scene(scene_variant(smooth, {}))
    d_femx = np.diag([4e-4, -1e-3])  # one FEMxDEM step of 1e-3 axial strain
    d_paper = np.diag([8e-4, -2e-3])  # one paper step of 2e-3

    def med(fn, k):
        fn()
        ts = []
        for _ in range(k):
            t0 = time.process_time()
            fn()
            ts.append(time.process_time() - t0)
        return 1e3 * float(np.median(ts))

    return {
        "femxdem_base": med(lambda: run_job(state, d_femx, p_femx, tangent=True), 6 * repeats),
        "femxdem_perturbed": med(
            lambda: run_job(state, d_femx, p_femx, substeps_like=d_femx, snapshot_out=False), 6 * repeats
        ),
        "femxdem_relaxed_base": med(lambda: run_job(state, d_femx, p_relax, tangent=True), repeats),
        "paper_base": med(lambda: run_job(state, d_paper, p_paper, tangent=True), repeats),
        "paper_perturbed": med(
            lambda: run_job(state, d_paper, p_paper, substeps_like=d_paper, snapshot_out=False), repeats
        ),
    }


def _initial_snapshot(out: Path) -> bytes | None:
    """The prepared RVE of a two-scale run folder (its store's step-0 snapshot of Gauss point 0)."""

    if not (out / "store").exists():
        return None
    store = open_store(f"local:{out / 'store'}")
    try:
        key = snapshot_key(run_id_of(out), 0, 0, "init")
        return store.get(key) if store.exists(key) else None
    finally:
        store.close()


def plot_biaxial(curves: dict[str, dict], fig_dir: Path, stem: str = "biaxial") -> list[Path]:
    """The paper's Fig. 2: (a) ``<stem>-q.png`` σ1 − σ3 and (b) ``<stem>-volumetric.png`` ε_v against ε1
    (with the zero-shear-strain DEM curve dashed, when given)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    style = {
        "pure DEM": dict(color="k", lw=1.6),
        DEM_ZERO_SHEAR_STRAIN: dict(color="0.5", lw=1.2, ls="--"),
        "two-scale smooth": dict(color="tab:blue", marker=".", ms=4),
        "two-scale frictional": dict(color="tab:red", marker=".", ms=4),
    }
    paths = []
    for key, ylabel, scale, name, title in (
        ("deviatoric_stress", "deviatoric stress σ₁ − σ₃ [kPa]", 1e-3, "q", "(a) stress–strain"),
        ("volumetric_strain", "volumetric strain ε_v [%] (contraction > 0)", 100.0, "volumetric", "(b) volume change"),
    ):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for label, c in curves.items():
            ax.plot(
                100.0 * np.asarray(c["axial_strain"], dtype=float),
                scale * np.asarray(c[key], dtype=float),
                label=label,
                **style.get(label, {}),
            )
        ax.set_xlabel("axial strain ε₁ [%]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        ax.legend()
        p = fig_dir / f"{stem}-{name}.png"
        fig.savefig(p, dpi=150, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    return paths


def _femxdem_runs(quick: bool) -> Iterator[tuple[str, Scene, str, Path]]:
    """FEMxDEM's settings: the speed figure (and, quick, the pair that goes through the peak)."""
    femx = [("smooth, FEMxDEM settings", "two-scale smooth")]
    if quick:
        femx.append(("frictional, FEMxDEM settings", "two-scale frictional"))
    total = QUICK_PEAK_STRAIN if quick else 0.12
    for label, case in femx:
        over = _femxdem_over(total, QUICK if quick else None)
        scene = scene_variant(SCENES / CASES[case], over, name=f"biaxial-{label.split(',')[0]}-femxdem-settings")
        yield label, scene, scene.name, SCENES / CASES[case]


def _platens_runs() -> Iterator[tuple[str, Scene, str, Path]]:
    """Quick only: the platens pair through the peak at the scenes' RVEs (the paper's
    frictional-vs-smooth claim)."""
    for label, case in PLATENS.items():
        total = QUICK_PLATENS_STRAIN[case]
        over = dict(
            QUICK_PLATENS,
            **{
                "macro.displacements.2.uy": -0.1 * total,  # the quarter is 0.1 m high
                "solver.macro.initial_increment": 2e-3 / total,
                "solver.macro.max_increment": 2e-3 / total,
            },
        )
        scene = scene_variant(SCENES / CASES[case], over, name=f"biaxial-{label.split(',')[0]}-400-grains")
        yield label, scene, scene.name, SCENES / CASES[case]


def _cost_runs() -> Iterator[tuple[str, Scene, str, Path]]:
    """Full only: the cost variants (a few steps at FEMxDEM's settings plus one ingredient)."""
    for label, extra in COST_VARIANTS.items():
        over = _femxdem_over(COST_STEPS * FEMXDEM_STRAIN_PER_STEP, extra)
        name = "biaxial-cost-" + label.split("+ ")[1].replace(" ", "-")
        scene = scene_variant(SCENES / CASES["two-scale smooth"], over, name=name)
        yield label, scene, name, SCENES / CASES["two-scale smooth"]


def _planned_runs(quick: bool, cost_variants: bool) -> Iterator[tuple[str, Scene, str, Path]]:
    """The study's runs in order, as ``(label, scene, folder under out_root, source scene path)``;
    each scene is built when its turn comes (also for the runs that ``only`` skips)."""
    for label, fname in CASES.items():
        over = dict(QUICK, **QUICK_DEM, **QUICK_TWO) if quick else {}
        scene = scene_variant(SCENES / fname, over)
        yield label, scene, fname.removesuffix(".toml"), SCENES / fname
    over = dict(QUICK, **QUICK_DEM) if quick else {}
    scene = scene_variant(
        SCENES / CASES["pure DEM"], {**over, "loading.shear": "strain"}, name="biaxial-dem-zero-shear-strain"
    )
    yield DEM_ZERO_SHEAR_STRAIN, scene, scene.name, SCENES / CASES["pure DEM"]
    yield from _femxdem_runs(quick)
    if quick:
        yield from _platens_runs()
    if not quick and cost_variants:
        yield from _cost_runs()


def _comparisons(curves: dict[str, dict], quick: bool) -> dict[str, Any]:
    """The study's curve comparisons (``smooth_vs_dem``, ``dem_zero_shear_strain_vs_dem``,
    ``femxdem_settings_vs_dem``, ``frictional_vs_smooth``)."""
    smooth_vs_dem = compare_curves(curves["pure DEM"], curves["two-scale smooth"])
    smooth_vs_dem["zero_shear_strain"] = compare_curves(curves[DEM_ZERO_SHEAR_STRAIN], curves["two-scale smooth"])
    dem_shear_strain_vs_stress = compare_curves(curves["pure DEM"], curves[DEM_ZERO_SHEAR_STRAIN])
    femx_vs_dem = compare_curves(curves["pure DEM"], curves["smooth, FEMxDEM settings"])
    pairs = {"two-scale": ("two-scale smooth", "two-scale frictional")}
    if quick:
        pairs["FEMxDEM settings"] = ("smooth, FEMxDEM settings", "frictional, FEMxDEM settings")
        pairs["400 grains"] = tuple(PLATENS)
    frictional_vs_smooth = {name: compare_platens(curves[a], curves[b]) for name, (a, b) in pairs.items()}
    return {
        "smooth_vs_dem": smooth_vs_dem,
        "dem_zero_shear_strain_vs_dem": dem_shear_strain_vs_stress,
        "femxdem_settings_vs_dem": femx_vs_dem,
        "frictional_vs_smooth": frictional_vs_smooth,
    }


def _cost_per_step(runs: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Per-step cost of the FEMxDEM-settings run, the two-scale smooth run and the cost variants."""
    return {
        k: {
            "wall_time_per_step_s_median": runs[k]["wall_time_per_step_s_median"],
            "newton_iterations": runs[k]["newton_iterations"],
            "rve_jobs_per_step": runs[k]["rve_jobs_per_step"],
        }
        for k in ["smooth, FEMxDEM settings", "two-scale smooth", *COST_VARIANTS]
        if k in runs
    }


def reproduce_biaxial(
    quick: bool = False,
    out_root: Path | None = None,
    workers: int = 2,
    figures_dir: Path | None = None,
    results_dir: Path | None = None,
    reuse: bool = False,
    only: tuple[str, ...] | None = None,
    cost_variants: bool = True,
) -> dict[str, Any] | None:
    """Run the three cases, the FEMxDEM-settings runs and (full) the cost variants; returns the
    study (also written as JSON).

    ``reuse``: a case whose folder holds a completed run of the same scene is read, not rerun (so
    the cases can be run by separate processes and then assembled); ``reuse="partial"`` also takes
    a run stopped before its end from its ``progress.json`` (reported as not completed). ``only``: run just these
    labels and return None (no study). ``cost_variants``: also run the cost variants (full only).
    """
    tag = "quick" if quick else "full"
    out_root = Path(out_root or Path("out") / f"reproduce-biaxial-{tag}")
    out_root.mkdir(parents=True, exist_ok=True)
    runs: dict[str, Any] = {}
    curves: dict[str, dict] = {}
    t_study = time.perf_counter()
    for label, scene, folder, scene_path in _planned_runs(quick, cost_variants):
        if only is not None and label not in only:
            continue
        runs[label], curves[label] = _run(label, scene, out_root / folder, workers, scene_path, reuse)

    if only is not None:
        return None
    compared = _comparisons(curves, quick)
    speed = runs["smooth, FEMxDEM settings"]
    job_ms = None
    if not quick:
        snap = _initial_snapshot(Path(runs["two-scale smooth"]["out"]))
        job_ms = job_cpu_costs(snap) if snap else None
    cost = _cost_per_step(runs)
    date = _dt.date.today().isoformat()
    study = {
        "date": date,
        "quick": quick,
        "command": "femdem reproduce biaxial" + (" --quick" if quick else ""),
        "workers": workers,
        "wall_time_s": time.perf_counter() - t_study,
        "load_at_end": _load(),
        "runs": runs,
        "curves": curves,
        "smooth_vs_dem": compared["smooth_vs_dem"],
        "dem_zero_shear_strain_vs_dem": compared["dem_zero_shear_strain_vs_dem"],
        "femxdem_settings_vs_dem": compared["femxdem_settings_vs_dem"],
        "frictional_vs_smooth": compared["frictional_vs_smooth"],
        "speed_femxdem_settings_s_per_step": speed["wall_time_per_step_s_median"],
        "cost_per_step": cost,
        "job_cpu_ms": job_ms,
        "cost_model": _cost_model(runs, job_ms),
    }
    results_dir = Path(results_dir or out_root)
    results_dir.mkdir(parents=True, exist_ok=True)
    path = results_dir / f"biaxial-{date}{'-quick' if quick else ''}.json"
    write_study_json(path, study)
    fig_dir = Path(figures_dir or out_root / "figures")
    figs = plot_biaxial({k: curves[k] for k in (*CASES, DEM_ZERO_SHEAR_STRAIN)}, fig_dir)
    if quick:
        figs += plot_biaxial({k: curves[k] for k in PLATENS}, fig_dir, stem="biaxial-platens")
    study.update(results=str(path), figures=[str(p) for p in figs])
    return study
