"""``femdem reproduce beam``: the paper's small notched beam, two-scale (issue 25 points 3, 5, 7).

Runs ``scenes/beam-two-scale.toml`` (bonded concrete RVEs adaptively activated, coupled-volume process
zone, half model, CMOD control) until the load has fallen below :data:`STOP_FRACTION` of its peak
(the run is then stopped after that committed step) or the program ends, and writes

* ``<results_dir>/beam-<date>[-quick].json`` (the day the run started): the inputs (the scene as run,
  seed, grading), versions, the P-CMOD and P-deflection curves, per step the active Gauss points,
  wall time, Newton iterations, RVE runs and cuts, the localized zone's width and length over CMOD
  (Gauss points whose RVE lost at least :data:`ZONE_THRESHOLD` of its bonds) and when it appears
  relative to the peak, and the initial stiffness against the same beam with the RVE's elastic moduli
  (an analytic run);
* ``<figures_dir>/beam-two-scale[-quick]-{p-cmod,p-deflection,zone}.png``.

``quick=True`` (the test suite's): a coarser mesh away from the notch, a 2-column band, smaller RVEs
(0.1-0.3 mm discs), 200 DEM steps per RVE run, larger CMOD steps. The ParaView fields per step are the
run's own VTU files (``<run>/paraview``).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import threading
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from femdem_macro.fe.coupled_volume import coupled_cell_size, represented_areas
from femdem_macro.fe.energy import external_work, secant_stored_energy
from femdem_macro.run_record import write_study_json
from femdem_macro.runner import RunCancelled, execute
from femdem_macro.scene_problem import build_mesh
from femdem_protocol.progress import core_seconds
from femdem_protocol.scene import parse_scene
from femdem_protocol.scene.dotted import set_dotted

from ..figures import save_figure
from .beam_zone import peak_index, post_peak_index, zone_extent

__all__ = [
    "SCENE",
    "STOP_FRACTION",
    "ZONE_THRESHOLD",
    "IMPLICIT",
    "QUICK",
    "REMOVE",
    "beam_scene",
    "markdown_tables",
    "reproduce_beam",
    "run_beam",
]

ROOT = Path(__file__).resolve().parents[4]
SCENE = ROOT / "scenes" / "beam-two-scale.toml"
STOP_FRACTION = 0.3  # stop once the load is below this fraction of its peak (past the peak)
QUICK_STOP_FRACTION = 0.8  # the quick study: once the load has fallen below 80 % of its peak
ZONE_THRESHOLD = 0.05  # a Gauss point is in the localized zone once its RVE lost 5 % of its bonds
#: an override value that removes the key from the scene (``beam_scene``)
REMOVE = object()
#: the scene's settings before 2026-12-25: bonds break inside Newton (dotted scene keys)
IMPLICIT: dict[str, Any] = {
    "solver.dem.explicit_breaking_after": 0,
    "solver.dem.explicit_breaking_max_dP": REMOVE,
    "solver.macro.easy_iterations": 4,
    "solver.macro.min_increment": 2.0e-5,
}
# the quick variant: dotted scene keys
QUICK: dict[str, Any] = {
    "material.d_min": 0.1e-3,
    "macro.mesh.coarse": 0.024,
    "macro.mesh.zone_width": 0.006,
    "macro.material.regularization.zone": [0.157, 0.008, 0.160, 0.080],
    "solver.dem.fixed_steps": 200,
    "macro.material.activation.fraction": 0.2,
    "solver.macro.tolerance": 5.0e-2,
    "solver.macro.max_iterations": 8,
    "solver.macro.initial_increment": 0.01,
    "solver.macro.max_increment": 0.02,
    # bonds break inside Newton (its 5 % tolerance converges with them, and the 80 % stop comes first)
    **IMPLICIT,
}


def beam_scene(quick: bool = False, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The scene dictionary of the study (``QUICK`` applied for ``quick``, then ``overrides``; a value
    :data:`REMOVE` removes the key)."""
    d = tomllib.loads(SCENE.read_text(encoding="utf-8"))
    for k, v in {**(QUICK if quick else {}), **(overrides or {})}.items():
        set_dotted(d, k, v, delete_marker=REMOVE)
    if quick:
        d["name"] = d["name"] + "-quick"
    return d


def rve_tension(scene_dict: dict[str, Any], cell: float, out: Path, final_strain: float = 3.0e-3) -> dict[str, Any]:
    """Uniaxial tension of the beam's RVE alone (scenes/concrete-rve-tension.toml's mixed control:
    sigma_xx = 0, pulled along y at 1e-7 per DEM step) with the beam scene's material and cell side
    ``cell`` [m]: the modulus (secant to 20 % of the peak), the tensile strength f_t and the strain at
    it, the stress after it (the first record below 50 % of the peak)."""
    import threading

    from femdem_rve.runs.rve import run_rve_scene

    d = tomllib.loads((ROOT / "scenes" / "concrete-rve-tension.toml").read_text(encoding="utf-8"))
    d["material"] = json.loads(json.dumps(scene_dict["material"])) | {"cell_size": cell}
    d["physics"] = dict(scene_dict["physics"])
    d["output"] = {"vtk": False, "figures": False}
    d["loading"].update(axial_strain=final_strain, strain_per_step=1e-7, record_every=2e-5)
    out.mkdir(parents=True, exist_ok=True)
    run_rve_scene(parse_scene(d, "rve tension"), out, on_event=None, cancel=threading.Event(), base_dir=out)
    doc = json.loads((out / "results.json").read_text())
    e = np.abs(np.asarray(doc["curve"]["axial_strain"], dtype=float))
    q = np.asarray(doc["curve"]["deviatoric_stress"], dtype=float)
    k = int(np.argmax(q))
    lin = q <= 0.2 * q[k]
    lin[k:] = False
    prep = doc["summary"]["preparation"]
    return {
        "cell_m": prep["cell_size"],
        "discs": prep["n_grains"],
        "bonds": prep["bonding"]["bonds"],
        "bond_coordination": prep["bonding"]["bond_coordination"],
        "solid_fraction": prep["solid_fraction"],
        "E_Pa": float(np.sum(q[lin] * e[lin]) / np.sum(e[lin] ** 2)),
        "f_t_Pa": float(q[k]),
        "strain_at_peak": float(e[k]),
        "peak_before_end": bool(k < len(q) - 1),
    }


def _read_steps(out: Path) -> list[dict]:
    for name in ("results.json", "progress.json"):
        p = out / name
        if p.exists():
            return json.loads(p.read_text())["steps"]
    return []


def run_beam(
    scene_dict: dict[str, Any],
    out: Path,
    *,
    workers: int = 0,
    stop_fraction: float = STOP_FRACTION,
    on_step=None,
    cancel_when=None,
    resume: bool = False,
) -> dict[str, Any]:
    """Run the beam scene into ``out`` and stop after the first committed step past the peak whose load is
    below ``stop_fraction`` of the peak, or after the first step at which ``cancel_when()`` (called after
    ``on_step``) is true; ``resume``: continue the run in ``out`` from its checkpoint (its steps count
    for the peak). Returns ``{"steps", "stop", "wall_s", "summary"}``."""
    out = Path(out)
    scene = parse_scene(scene_dict, "beam scene")
    cancel = threading.Event()
    loads: list[float] = [float(s["load"]) for s in _read_steps(out)] if resume else []
    stop: dict[str, Any] = {"reason": "program end"}

    def on_event(ev: dict) -> None:
        if ev.get("type") != "step":
            return
        steps = json.loads((out / "progress.json").read_text())["steps"]
        s = steps[-1]
        loads.append(float(s["load"]))
        if on_step is not None:
            on_step(s)
        k = post_peak_index(np.asarray(loads), stop_fraction)
        if k is not None and not cancel.is_set():
            stop.update(reason=f"load below {stop_fraction:g} of the peak", step=int(s["step"]))
            cancel.set()
        elif cancel_when is not None and not cancel.is_set() and cancel_when():
            stop.update(reason="cancel_when", step=int(s["step"]))
            cancel.set()

    t0 = time.perf_counter()
    cpu0 = core_seconds()
    summary: dict[str, Any] = {}
    try:
        summary = execute(scene, out, workers=workers, on_event=on_event, cancel=cancel, resume=resume)
    except RunCancelled:
        if "step" not in stop:
            raise
    wall = time.perf_counter() - t0
    core_s = core_seconds() - cpu0  # this process and its DEM workers (ended and waited for by execute)
    doc = {"steps": _read_steps(out), "stop": stop, "wall_s": wall, "core_s": core_s, "summary": summary}
    (out / "study-stop.json").write_text(json.dumps({"stop": stop, "wall_s": wall, "core_s": core_s}) + "\n")
    return doc


def isotropic_fit(A0: np.ndarray) -> tuple[float, float, float]:
    """(λ, μ, anisotropy) of the 2D isotropic tensor nearest to ``A0`` (Pa; plane strain): λ + μ from
    the mean of A_xxxx, A_yyyy, A_xxyy, A_yyxx (the bulk part), μ the mean of the two shear moduli
    (A_xxxx + A_yyyy - A_xxyy - A_yyxx)/4 and the mean of the A_xyxy family; anisotropy the Frobenius
    norm of A0 minus that tensor over the norm of A0 [-]."""
    A = np.asarray(A0, dtype=float)
    k = 0.25 * (A[0, 0, 0, 0] + A[1, 1, 1, 1] + A[0, 0, 1, 1] + A[1, 1, 0, 0])  # λ + μ
    mu1 = 0.25 * (A[0, 0, 0, 0] + A[1, 1, 1, 1] - A[0, 0, 1, 1] - A[1, 1, 0, 0])
    mu2 = 0.25 * (A[0, 1, 0, 1] + A[1, 0, 1, 0] + A[0, 1, 1, 0] + A[1, 0, 0, 1])
    mu = 0.5 * (mu1 + mu2)
    lam = k - mu
    eye = np.eye(2)
    iso = lam * np.einsum("ij,kl->ijkl", eye, eye) + mu * (
        np.einsum("ik,jl->ijkl", eye, eye) + np.einsum("il,jk->ijkl", eye, eye)
    )
    return float(lam), float(mu), float(np.linalg.norm(A - iso) / np.linalg.norm(A))


def skew_fraction(A0: np.ndarray) -> float:
    """‖𝔸 − 𝔸ˢ‖ / ‖𝔸‖ with 𝔸ˢ_IJKL = ½ (𝔸_IJKL + 𝔸_JIKL) [-]: how far the measured tangent's stress is from
    symmetric (a DEM cell's Σ f ⊗ l / V is symmetric only in moment equilibrium, which a finite relaxation
    reaches approximately)."""
    A = np.asarray(A0, dtype=float)
    return float(np.linalg.norm(0.5 * (A - A.transpose(1, 0, 2, 3))) / np.linalg.norm(A))


def _analytic_stiffness(scene_dict: dict[str, Any], A0: np.ndarray, out: Path, cmod: float) -> dict[str, Any]:
    """P/CMOD of the same beam (mesh, plates, CMOD control) with the isotropic elastic law nearest to
    the RVE's measured initial tangent A0 (:func:`isotropic_fit`): one step to ``cmod``."""
    A = np.asarray(A0, dtype=float)
    lam, mu, aniso = isotropic_fit(A)
    c11 = 0.5 * (A[0, 0, 0, 0] + A[1, 1, 1, 1])
    E = mu * (3 * lam + 2 * mu) / (lam + mu)
    nu = lam / (2 * (lam + mu))
    d = json.loads(json.dumps(scene_dict))
    d["name"] = d["name"] + "-analytic"
    for k in ("physics", "material"):
        d.pop(k, None)
    d["macro"]["material"] = {"model": "saint-venant-kirchhoff", "E": E, "nu": nu}
    d["solver"].pop("dem", None)
    d["solver"]["macro"].update(tangent="exact", tolerance=1e-8, norm="residual")
    d["solver"]["macro"].pop("tangent_update", None)
    t1 = cmod / float(d["macro"]["cmod"]["value"])  # one step to the two-scale run's first CMOD
    d["macro"]["program"]["points"] = [[0.0, 0.0], [t1, t1]]
    d["solver"]["macro"].update(initial_increment=1.0, max_increment=1.0, min_increment=1e-3)
    d["output"] = {"vtk": False, "figures": False, "acoustic_tensor": False}
    execute(parse_scene(d, "analytic beam"), out, workers=0)
    s = json.loads((out / "results.json").read_text())["steps"][-1]
    return {
        "E_Pa": float(E),
        "nu": float(nu),
        "A_xxxx_Pa": float(c11),
        "anisotropy": aniso,
        "skew_fraction": skew_fraction(A),
        "cmod_m": float(s["cmod"]),
        "load_N": float(s["load"]),
        "stiffness_N_per_m": float(s["load"] / s["cmod"]),
    }


def _zone_series(steps: list[dict], scene_dict: dict[str, Any]) -> tuple[list[dict], dict[str, Any]]:
    scene = parse_scene(scene_dict, "beam scene")
    mesh = build_mesh(scene)
    areas, X = represented_areas(mesh, 2)
    X = X.reshape(-1, 2)
    side = np.sqrt(areas.ravel())
    m = scene.macro.mesh
    rows = []
    for s in steps:
        frac = np.asarray(s.get("broken_bond_fraction") or np.zeros(len(side)), dtype=float)
        z = zone_extent(
            X,
            side,
            np.nan_to_num(frac),
            threshold=ZONE_THRESHOLD,
            notch_depth=m.notch_depth,
            centre=0.5 * m.length,
            half=m.half,
        )
        rows.append({"step": s["step"], "cmod_m": s["cmod"], **z})
    geo = {"gauss_points": int(len(side)), "elements": int(len(mesh.cells)), "nodes": int(mesh.n_nodes)}
    return rows, geo


def _clapeyron_energy(P: np.ndarray, F: np.ndarray, dV: np.ndarray) -> float:
    """½ Σ P:(F − I) ΔV [J]: the internal work of a linear response P = 𝔸:(F − I) loaded proportionally from
    F = I (Clapeyron), whatever the symmetry of 𝔸 (unlike ½ S:E, which misses the work of a skew S on the
    rotations)."""
    H = np.asarray(F, dtype=float) - np.eye(2)
    return float(0.5 * np.sum(np.einsum("nij,nij->n", np.asarray(P, dtype=float), H) * np.asarray(dV).ravel()))


def _energy(steps: list[dict], scene_dict: dict[str, Any]) -> dict[str, list[float]]:
    """Per step the external work W = ∫ P dδ (trapezoid from (0, 0), J), the Gauss points' secant stored
    energy Ψ = Σ ½ S:E ΔV (J; ΔV = w det J · b, × 2 on a half model), D = W − Ψ (J) of the whole beam, and
    the Clapeyron measure ½ Σ P:(F − I) ΔV (J; :func:`_clapeyron_energy`), which equals W while the
    response is linear."""
    scene = parse_scene(scene_dict, "beam scene")
    m = scene.macro.mesh
    areas, _ = represented_areas(build_mesh(scene), 2)
    dV = areas.ravel() * m.thickness * (2.0 if m.half else 1.0)
    P = np.r_[0.0, [s["load"] for s in steps]]
    d = np.r_[0.0, [s["deflection"] for s in steps]]
    work = [external_work(P[: i + 2], d[: i + 2]) for i in range(len(steps))]
    stored = [secant_stored_energy(np.asarray(s["gauss"]["P"]), np.asarray(s["gauss"]["F"]), dV) for s in steps]
    clap = [_clapeyron_energy(np.asarray(s["gauss"]["P"]), np.asarray(s["gauss"]["F"]), dV) for s in steps]
    return {
        "work_J": work,
        "stored_J": stored,
        "dissipated_J": [w - s for w, s in zip(work, stored, strict=True)],
        "clapeyron_J": clap,
    }


def _save(fig, path: Path) -> str:
    """Lay out, write (120 dpi) and close ``fig``; the path as a string."""
    return str(save_figure(fig, path))


def _figures(doc: dict, figs: Path, tag: str) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs.mkdir(parents=True, exist_ok=True)
    c = doc["curves"]
    cm = np.asarray(c["cmod_m"]) * 1e6
    P = np.asarray(c["load_N"])
    dl = np.asarray(c["deflection_m"]) * 1e6
    k = doc["peak"]["step_index"]
    paths = []
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(np.r_[0, cm], np.r_[0, P], ".-", lw=1)
    ax.plot(cm[k], P[k], "o", mfc="none", label=f"peak {P[k]:.0f} N")
    z = doc["zone"]["appears"]
    if z is not None:
        ax.axvline(z["cmod_m"] * 1e6, color="0.6", ls="--", lw=0.8, label="zone appears")
    sk = doc.get("analytic_elastic")
    if sk:
        ax.plot(
            [0, cm[min(3, len(cm) - 1)]],
            [0, sk["stiffness_N_per_m"] * cm[min(3, len(cm) - 1)] * 1e-6],
            "k:",
            lw=1,
            label="elastic, RVE moduli",
        )
    ax.set_xlabel("CMOD [µm]")
    ax.set_ylabel("P [N]")
    ax.set_title("notched beam, two-scale: P–CMOD")
    ax.legend(fontsize=8)
    paths.append(_save(fig, figs / f"{tag}-p-cmod.png"))
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot(np.r_[0, dl], np.r_[0, P], ".-", lw=1)
    ax.set_xlabel("load-point deflection δ [µm]")
    ax.set_ylabel("P [N]")
    ax.set_title("notched beam, two-scale: P–deflection")
    paths.append(_save(fig, figs / f"{tag}-p-deflection.png"))
    zr = doc["zone"]["per_step"]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    zc = np.array([r["cmod_m"] for r in zr]) * 1e6
    ax.plot(zc, [r["length"] * 1e3 for r in zr], ".-", label="length (from the notch tip)")
    ax.plot(zc, [r["width_max"] * 1e3 for r in zr], ".-", label="width (largest row)")
    ax.plot(zc, [r["width_mean"] * 1e3 for r in zr], ".-", label="width (mean over rows)")
    ax.axvline(cm[k], color="k", ls=":", lw=0.8, label="peak")
    ax.set_xlabel("CMOD [µm]")
    ax.set_ylabel("[mm]")
    ax.set_title(f"localized zone (RVEs with ≥ {100 * ZONE_THRESHOLD:g} % bonds broken)")
    ax.legend(fontsize=8)
    paths.append(_save(fig, figs / f"{tag}-zone.png"))
    return paths


def _targets(steps: list[dict], scene_dict: dict[str, Any]) -> list[float]:
    """Each step's CMOD target cmod.value × program(t) [m]."""
    pts = np.asarray(scene_dict["macro"]["program"]["points"], dtype=float)
    value = float(scene_dict["macro"]["cmod"]["value"])
    return [float(value * np.interp(s["t"], pts[:, 0], pts[:, 1])) for s in steps]


def study_record(scene_dict: dict[str, Any], run: dict[str, Any], run_dir: Path, quick: bool) -> dict[str, Any]:
    """The study's record from a run (:func:`run_beam`'s answer) and its folder."""
    steps = run["steps"]
    load = np.array([s["load"] for s in steps], dtype=float)
    k = peak_index(load)
    zone, geo = _zone_series(steps, scene_dict)
    first = next((i for i, r in enumerate(zone) if r["points"] > 0), None)
    per_step = [
        {
            "step": s["step"],
            "cmod_m": s["cmod"],
            "load_N": s["load"],
            "deflection_m": s["deflection"],
            "active_points": s.get("active_points"),
            "inner_points": s.get("inner_points"),
            "newton_iterations": s["newton_iterations"],
            "residual_N_per_m": (s.get("residuals") or [None])[-1],
            "cuts": s.get("cuts", 0),
            "rve_jobs": s.get("rve_jobs"),
            "wall_time_s": s["wall_time_s"],
            "dem_s": (s.get("cost") or {}).get("dem_s"),
            "dem_cpu_s": s.get("dem_cpu_s"),
            "broken_points": int(
                np.count_nonzero(np.nan_to_num(np.asarray(s.get("broken_bond_fraction") or [0.0])) > 0)
            ),
        }
        for s in steps
    ]
    stop = dict(run["stop"])
    failure = None
    ended = (run.get("summary") or {}).get("stop") or {}
    if stop.get("reason") == "program end" and ended and not ended.get("completed", True):
        # the program did not end: the run stopped on a step it could not converge
        value = float(scene_dict["macro"]["cmod"]["value"])
        pts = np.asarray(scene_dict["macro"]["program"]["points"], dtype=float)

        def cmod(t: float) -> float:
            return float(value * np.interp(t, pts[:, 0], pts[:, 1]))

        stop = {"reason": f"the run stopped: {ended['reason']}", "step": int(ended["failed_step"])}
        failure = {
            "failed_step": int(ended["failed_step"]),
            "t": float(ended["t"]),
            "cmod_m": cmod(ended["t"]),
            "reason": ended["reason"],
            "attempts": [
                {
                    "cmod_target_m": cmod(a["t_new"]),
                    "cmod_increment_m": cmod(a["t_new"]) - cmod(a["t_old"]),
                    "reason": a["reason"],
                    "residuals_N_per_m": a["residuals"],
                }
                for a in ended.get("attempts", [])
            ],
            "last_converged_residuals_N_per_m": steps[-1].get("residuals"),
        }
    doc: dict[str, Any] = {
        "format": "femdem-beam/1",
        "failure": failure,
        "energy": _energy(steps, scene_dict),
        "loadavg_1_5_15_at_end": [round(x, 2) for x in os.getloadavg()],
        "cpus": os.cpu_count(),
        "quick": quick,
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "scene": scene_dict,
        "seed": scene_dict["material"]["seed"],
        "run_dir": str(run_dir),
        "mesh": geo,
        "stop": stop,
        "completed_program": bool((run.get("summary") or {}).get("completed", False)),
        "wall_s": run["wall_s"],
        "core_seconds": run.get("core_s"),  # the run's: this process and its DEM workers
        "cmod_targets_m": _targets(steps, scene_dict),
        "curves": {
            "cmod_m": [s["cmod"] for s in steps],
            "load_N": load.tolist(),
            "deflection_m": [s["deflection"] for s in steps],
        },
        "peak": {
            "step_index": k,
            "step": steps[k]["step"],
            "load_N": float(load[k]),
            "cmod_m": float(steps[k]["cmod"]),
            "deflection_m": float(steps[k]["deflection"]),
        },
        "last": {"load_N": float(load[-1]), "load_over_peak": float(load[-1] / load[k]), "cmod_m": steps[-1]["cmod"]},
        "per_step": per_step,
        "totals": {
            "steps": len(steps),
            "newton_iterations": int(sum(s["newton_iterations"] for s in steps)),
            "cuts": int(sum(s.get("cuts", 0) for s in steps)),
            "rve_jobs": int(sum(s.get("rve_jobs", 0) for s in steps)),
            "active_points_end": steps[-1].get("active_points"),
            "wall_in_steps_s": float(sum(s["wall_time_s"] for s in steps)),
            "dem_cpu_s_workers": float(sum(s.get("dem_cpu_s") or 0.0 for s in steps)),
        },
        "zone": {
            "threshold_broken_bond_fraction": ZONE_THRESHOLD,
            "per_step": zone,
            "appears": None
            if first is None
            else {
                "step": zone[first]["step"],
                "cmod_m": zone[first]["cmod_m"],
                "load_over_peak": float(load[first] / load[k]),
                "before_peak": bool(first < k),
                "cmod_over_peak_cmod": float(zone[first]["cmod_m"] / steps[k]["cmod"]),
            },
            "at_peak": zone[k],
            "at_end": zone[-1],
        },
    }
    return doc


def _cell_side(run_dir: Path) -> float:
    """The coupled RVE cell side the run used (its log's 'coupled volume: RVE cell side ... m') [m]."""
    scene = json.loads((run_dir / "manifest.json").read_text())["scene"]
    mesh = build_mesh(parse_scene(scene, "beam scene"))
    reg = scene["macro"]["material"]["regularization"]
    return float(
        coupled_cell_size(mesh, tuple(reg["zone"]), tolerance=reg["tolerance"], d_max=scene["material"]["d_max"]).side
    )


def reproduce_beam(
    quick: bool = False,
    out_root: Path | None = None,
    results_dir: Path | None = None,
    figures_dir: Path | None = None,
    workers: int = 0,
    reuse: bool | str = False,
) -> dict[str, Any]:
    """Run the study (module docstring) and write its record and figures. ``reuse``: take the run already
    in ``out_root/beam-{quick,full}`` if it ended (study-stop.json) instead of running it again;
    ``"partial"``: also a run that was stopped before (its committed steps).
    Returns the record with ``results``, ``figures`` and ``ok``."""
    date = _dt.datetime.now(_dt.UTC).date().isoformat()  # the record is named by the day its run started
    out_root = Path(out_root or Path("out") / ("reproduce-beam" + ("-quick" if quick else "")))
    run_dir = out_root / ("beam-quick" if quick else "beam-full")
    scene_dict = beam_scene(quick)
    if reuse == "partial" and not (run_dir / "study-stop.json").exists():  # a run stopped before its end
        man = json.loads((run_dir / "manifest.json").read_text())
        steps = _read_steps(run_dir)
        stop = {
            "reason": "stopped before the stop rule (the run was ended by hand: see the docs)",
            "step": steps[-1]["step"],
        }
        started = _dt.datetime.fromisoformat(man["started"]).timestamp()
        wall = (run_dir / "progress.json").stat().st_mtime - started  # to the last committed step
        run = {"steps": steps, "stop": stop, "wall_s": wall, "core_s": None, "summary": man.get("summary")}
    elif reuse and (run_dir / "study-stop.json").exists():
        st = json.loads((run_dir / "study-stop.json").read_text())
        man = json.loads((run_dir / "manifest.json").read_text())
        run = {
            "steps": _read_steps(run_dir),
            "stop": st["stop"],
            "wall_s": st["wall_s"],
            "core_s": st.get("core_s"),
            "summary": man.get("summary"),
        }
    else:
        run = run_beam(
            scene_dict, run_dir, workers=workers, stop_fraction=QUICK_STOP_FRACTION if quick else STOP_FRACTION
        )
    doc = study_record(scene_dict, run, run_dir, quick)
    date = (json.loads((run_dir / "manifest.json").read_text()).get("started") or date)[:10]
    doc["rve_tension"] = rve_tension(scene_dict, _cell_side(run_dir), run_dir.parent / (run_dir.name + "-rve-tension"))
    A0 = np.load(run_dir / "checkpoint.npz", allow_pickle=True)["field_A0"][0]
    doc["analytic_elastic"] = _analytic_stiffness(
        scene_dict, A0, run_dir.parent / (run_dir.name + "-analytic"), cmod=float(doc["curves"]["cmod_m"][0])
    )
    first = doc["per_step"][0]
    doc["analytic_elastic"]["two_scale_first_step_stiffness_N_per_m"] = first["load_N"] / first["cmod_m"]
    doc["analytic_elastic"]["ratio"] = (
        doc["analytic_elastic"]["two_scale_first_step_stiffness_N_per_m"] / doc["analytic_elastic"]["stiffness_N_per_m"]
    )
    res_dir = Path(results_dir or out_root)
    res_dir.mkdir(parents=True, exist_ok=True)
    path = res_dir / f"beam-{date}{'-quick' if quick else ''}.json"
    tag = "beam-two-scale" + ("-quick" if quick else "")
    doc["figures"] = _figures(doc, Path(figures_dir or out_root / "figures"), tag)
    write_study_json(path, doc)
    doc["results"] = str(path)
    doc["ok"] = bool(doc["peak"]["step_index"] < len(doc["per_step"]) - 1)
    return doc


def markdown_tables(doc: dict[str, Any]) -> str:
    """The record's headline numbers and per-step cost as markdown (docs/beam-two-scale.md)."""
    pk, last, tot = doc["peak"], doc["last"], doc["totals"]
    z = doc["zone"]
    ap = z["appears"]
    a = doc.get("analytic_elastic") or {}
    lines = [
        "| quantity | measured |",
        "|---|---|",
        f"| peak load | {pk['load_N']:.1f} N at CMOD {pk['cmod_m'] * 1e6:.2f} µm, δ {pk['deflection_m'] * 1e6:.2f} µm "
        f"(step {pk['step']}) |",
        f"| last step | {last['load_N']:.1f} N = {100 * last['load_over_peak']:.1f} % of the peak at CMOD "
        f"{last['cmod_m'] * 1e6:.2f} µm ({doc['stop']['reason']}) |",
        f"| steps, Newton iterations, cuts | {tot['steps']}, {tot['newton_iterations']}, {tot['cuts']} |",
        f"| RVE runs | {tot['rve_jobs']} |",
        f"| active Gauss points at the end | {tot['active_points_end']} of {doc['mesh']['gauss_points']} |",
        f"| wall time (steps / whole run) | {tot['wall_in_steps_s']:.0f} s / {doc['wall_s']:.0f} s |",
        "| core-seconds (the run's process and its DEM workers) | "
        + (f"{doc['core_seconds']:.0f} |" if doc.get("core_seconds") is not None else "not recorded |"),
    ]
    if a:
        lines.append(
            f"| initial P/CMOD: two-scale / analytic (E = {a['E_Pa'] / 1e9:.3f} GPa, ν = {a['nu']:.3f}) | "
            f"{a['ratio']:.4f} (A0 anisotropy {100 * a['anisotropy']:.1f} %) |"
        )
    if ap is not None:
        lines.append(
            f"| localized zone appears | step {ap['step']}, CMOD {ap['cmod_m'] * 1e6:.2f} µm = "
            f"{ap['cmod_over_peak_cmod']:.2f} × the peak's, load {100 * ap['load_over_peak']:.0f} % of the peak, "
            f"{'before' if ap['before_peak'] else 'after'} the peak |"
        )
    for key, name in (("at_peak", "at the peak"), ("at_end", "at the end")):
        r = z[key]
        lines.append(
            f"| zone {name}: length, width (largest row / mean) | {r['length'] * 1e3:.2f} mm, "
            f"{r['width_max'] * 1e3:.2f} / {r['width_mean'] * 1e3:.2f} mm ({r['points']} points) |"
        )
    e = doc.get("energy")
    if e:
        lines.append(
            f"| energy at the end: W = ∫P dδ, Ψ (secant), D = W − Ψ | {e['work_J'][-1] * 1e3:.3f} mJ, "
            f"{e['stored_J'][-1] * 1e3:.3f} mJ, {e['dissipated_J'][-1] * 1e3:.3f} mJ |"
        )
    lines += [
        "",
        "| step | CMOD [µm] | P [N] | δ [µm] | active | Newton | cuts | RVE runs | wall [s] | zone length [mm] | "
        "zone width [mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s, r in zip(doc["per_step"], z["per_step"], strict=True):
        lines.append(
            f"| {s['step']} | {s['cmod_m'] * 1e6:.2f} | {s['load_N']:.1f} | {s['deflection_m'] * 1e6:.2f} | "
            f"{s['active_points']} | {s['newton_iterations']} | {s['cuts']} | {s['rve_jobs']} | "
            f"{s['wall_time_s']:.1f} | {r['length'] * 1e3:.2f} | {r['width_max'] * 1e3:.2f} |"
        )
    return "\n".join(lines) + "\n"
