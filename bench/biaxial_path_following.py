"""Path-following methods for the two-scale biaxial test through its peak (issue 21, item 2).

Each method is a set of ``solver.*`` overrides of ``scenes/biaxial-two-scale-smooth.toml`` or
``-frictional.toml`` (the paper's forward tangent, ε = 2e-5, the scenes' RVE loading: ΔF at 1e-6
strain per DEM step + 500 fixed steps), run in this process (``workers = 0``) to ``--strain``
(default 12 %) in 0.2 % steps, dt_min = 1e-3 % of axial strain (the scenes' 1e-4 of 10 %).
Reduced sizes (``--grains``: 100-disc RVEs of 2-8 mm as ``reproduce_biaxial.QUICK``; ``--nx``:
mesh; ``--share``: the smooth case with mirror-pair RVEs and shared histories, so its 16 Gauss
points cost one RVE history). Per method it reports: reached strain, completed, iterations per
converged step (median, max; through the peak), cut attempts, RVE jobs (material calls) and DEM
steps, CPU seconds of the process (the DEM runs in it) per % of axial strain, smallest converged
step, and every converged step's residual recomputed from its Gauss-point P
(``hard.through_peak.residual_check``) against 0.5 % of the force scale; for ``newmark`` the
largest kinetic energy over the external work. Commands (repository root; a loaded 2-core host)::

    nice -n 10 .venv/bin/python bench/biaxial_path_following.py smooth --methods scene secant-trust
    nice -n 10 .venv/bin/python bench/biaxial_path_following.py frictional --nx 2 --methods scene

Results go to ``bench/results/biaxial-path-following-<case>-<size>.json`` (one record per method,
merged with the file's earlier records; the command, seed, versions and host load in each).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from femdem_protocol.scene import parse_scene  # noqa: E402
from femdem_protocol.scene.dotted import set_dotted  # noqa: E402

#: the methods: solver overrides over the scene's own settings
METHODS: dict[str, dict] = {
    # the scenes' settings: forward tangent once per attempt, contact-network fallback with Aitken, 10 iterations
    "scene": {},
    # (a) backtracking line search on ‖R_f‖ over the scene's Newton
    "line-search": {"solver.macro.line_search": True},
    # (a) trust region on the trial ΔF (10 x the nominal step's axial strain)
    "trust": {"solver.macro.max_trial_strain": 0.02},
    # (a) the hard case through-peak's Newton: Broyden updates, trust region, 15 iterations, no fallback
    "secant-trust": {"solver.macro.secant": True, "solver.macro.fallback_tangent": False,
                     "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                     "solver.macro.max_trial_strain": 0.02},
    # (a) secant-trust, and a fresh tangent at the iterate after a stall (heterogeneous problems)
    "secant-trust-refresh": {"solver.macro.secant": True, "solver.macro.fallback_tangent": False,
                             "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                             "solver.macro.max_trial_strain": 0.02, "solver.macro.refresh_tangent_on_stall": True},
    # (a) Powell's dogleg trust region on the Broyden model (MINPACK's hybrid method), ΔF capped as above
    "dogleg": {"solver.macro.dogleg": True, "solver.macro.fallback_tangent": False,
               "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
               "solver.macro.max_trial_strain": 0.02},
    # (b) arc length along the last increment (a local control after localization), ΔF capped as above
    "arc-length": {"solver.macro.path_following": "arc-length", "solver.macro.fallback_tangent": False,
                   "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                   "solver.macro.max_trial_strain": 0.02},
    # (b) arc length with the RVE relaxed to a tolerance (quasi-static) instead of 500 fixed DEM steps
    "arc-length-tolrelax": {"solver.macro.path_following": "arc-length", "solver.macro.fallback_tangent": False,
                            "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                            "solver.macro.max_trial_strain": 0.02, "solver.dem.relaxation": "tolerance"},
    # (d) every RVE run of a step (base, perturbed, every iterate) applies its ΔF in the same 2000 DEM steps
    # (1e-6 strain per DEM step at the nominal 0.2 % step), so P(ΔF) does not jump where
    # ceil(max|ΔF| / strain_per_step) changes between iterates
    "secant-trust-substeps": {"solver.macro.secant": True, "solver.macro.fallback_tangent": False,
                              "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                              "solver.macro.max_trial_strain": 0.02, "solver.dem.substeps": 2000},
    "arc-length-substeps": {"solver.macro.path_following": "arc-length", "solver.macro.fallback_tangent": False,
                            "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                            "solver.macro.max_trial_strain": 0.02, "solver.dem.substeps": 2000},
    # (a) the same with the line search
    "secant-trust-ls": {"solver.macro.secant": True, "solver.macro.fallback_tangent": False,
                        "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                        "solver.macro.max_trial_strain": 0.02, "solver.macro.line_search": True},
    # (c) implicit macro dynamics, Newmark average acceleration, the specimen's mass (2200 kg/m³: 2600 x a
    # solid fraction 0.85) over the scene's Newton; 12 % in 1.2 s: the RVE's own physical loading rate
    # (1e-6 strain per DEM step of ~1e-5 s for 2-8 mm discs: 0.1 /s)
    "newmark-physical": {"solver.macro.dynamics": "newmark", "solver.macro.density": 2200.0,
                         "solver.macro.loading_time": 1.2},
    # ... 12 x faster (1.2 /s): the mass term M/(beta dt^2) ~ 10 % of K's diagonal
    "newmark-fast": {"solver.macro.dynamics": "newmark", "solver.macro.density": 2200.0,
                     "solver.macro.loading_time": 0.1},
    # (d) the RVE's relaxation: tolerance-based instead of a fixed number of DEM steps
    "secant-trust-tolrelax": {"solver.macro.secant": True, "solver.macro.fallback_tangent": False,
                              "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                              "solver.macro.max_trial_strain": 0.02, "solver.dem.relaxation": "tolerance"},
    # (d) longer fixed relaxation (2000 instead of 500 DEM steps)
    "secant-trust-fixed2000": {"solver.macro.secant": True, "solver.macro.fallback_tangent": False,
                               "solver.macro.max_iterations": 15, "solver.macro.easy_iterations": 8,
                               "solver.macro.max_trial_strain": 0.02, "solver.dem.fixed_steps": 2000},
}
QUICK = {"material.n_grains": 100, "material.d_min": 2.0e-3, "material.d_max": 8.0e-3}
STEP, STEP_MIN = 2.0e-3, 1.0e-5  # axial strain per step (first and largest), smallest before the run stops
TOLERANCE = 5.0e-3


def scene_dict(case: str, method: str, strain: float, grains: int | None, nx: int, share: bool) -> dict:
    d = tomllib.loads((ROOT / "scenes" / f"biaxial-two-scale-{case}.toml").read_text(encoding="utf-8"))
    d["name"] = f"path-following-{case}-{method}"
    over = {"output.vtk": False, "output.figures": False, "macro.mesh.nx": nx, "macro.mesh.ny": nx}
    if grains is not None:
        over.update(QUICK, **{"material.n_grains": grains})
    if share:
        over.update({"macro.material.model": "rve", "macro.material.mirror_pair": True,
                     "macro.material.share_histories": True})
    over.update(METHODS[method])
    for k, v in over.items():
        set_dotted(d, k, v)
    d["macro"]["displacements"][2]["uy"] = -strain * d["macro"]["mesh"]["height"]
    sm = d["solver"]["macro"]
    sm["initial_increment"] = sm["max_increment"] = STEP / strain
    sm["min_increment"] = STEP_MIN / strain
    return d


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    return {"median": float(np.median(x)), "max": float(x.max()), "n": int(x.size)} if x.size else \
        {"median": None, "max": None, "n": 0}


def measure(case: str, method: str, strain: float, grains: int | None, nx: int, share: bool,
            keep: Path | None = None, from_dir: Path | None = None) -> dict:
    """Run the method (or, with ``from_dir``, summarise a run folder kept earlier with ``keep``:
    its CPU time is then the DEM CPU its steps report plus the FE time, its wall the steps' sum)."""
    from femdem_studies.hard.through_peak import run_two_scale_case, two_scale_case_facts

    scene = parse_scene(scene_dict(case, method, strain, grains, nx, share), source="bench path following")
    if from_dir is not None:
        doc = json.loads((from_dir / "results.json").read_text())
        summary = json.loads((from_dir / "summary.json").read_text())
        wall = float(sum(s.get("wall_time_s") or 0.0 for s in doc["steps"]))
        run = two_scale_case_facts(scene, summary, doc, wall)
        cpu = wall  # in-process runs (workers = 0) on a core of their own: CPU ≈ wall
    else:
        cpu0, t0 = time.process_time(), time.perf_counter()
        run = run_two_scale_case(scene, keep, prefix="femdem-pf-", workers=0)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - t0
    steps, curve, summary = run["steps"], run["curve"], run["summary"]
    e = np.asarray(curve["axial_strain"], dtype=float)
    q = np.asarray(curve["deviatoric_stress"], dtype=float)
    i_pk = int(np.argmax(q)) if q.size else 0
    its = np.array([s["newton_iterations"] for s in steps])
    es = np.array([s["axial_strain"] for s in steps])
    win = (es >= e[i_pk] - 0.005) & (es <= e[i_pk] + 0.01)
    inc = np.array([s["increment"] for s in steps]) * (strain / float(scene.macro.program.points[-1][0]))
    failed = run["failed"]
    reasons: dict[str, int] = {}
    for a in failed:
        k = a["reason"].split(":")[0]
        reasons[k] = reasons.get(k, 0) + 1
    ratio = run["ratio"]
    # the residual floor of the cut attempts: their smallest ‖R_f‖ over the force scale of the step that
    # then converged (how close the stalled iterations came to the tolerance)
    scale = {r["step"]: r["scale_N"] for r in run["residuals"]}
    floors = [min(a["residuals"]) / scale[s["step"]] for s in steps for a in (s.get("failed_attempts") or [])
              if a.get("residuals")]
    reached = float(e[-1]) if e.size else 0.0
    rec = {
        "case": case, "method": method, "overrides": METHODS[method], "strain_target": strain,
        "n_grains": scene.material.n_grains, "mesh": f"{nx}x{nx} Q8", "share_histories": share,
        "seed": scene.material.seed, "completed": bool(summary.get("completed")), "reached_axial_strain": reached,
        "stop": (summary.get("stop") or {}).get("reason"),
        "steps": len(steps), "iterations": _stats(its), "iterations_through_peak": _stats(its[win]),
        "cut_attempts": len(failed), "cut_reasons": reasons,
        "cut_attempt_iterations": int(sum(a["iterations"] for a in failed)),
        "cut_attempt_residual_floor": _stats(floors),
        "rve_jobs": summary.get("rve_jobs"), "dem_steps": summary.get("dem_steps"),
        "material_calls": int(sum(s.get("material_calls") or 0 for s in steps)),
        "cpu_s": cpu, "wall_s": wall, "cpu_s_per_percent_strain": cpu / max(100 * reached, 1e-9),
        "smallest_step_strain": float(inc.min()) if inc.size else None,
        "residual_over_scale_max": float(ratio.max()) if ratio.size else None,
        "every_step_residual_below_tol": bool(ratio.size) and bool(np.all(ratio <= TOLERANCE * (1 + 1e-9))),
        "peak_q_Pa": float(q[i_pk]) if q.size else None, "strain_at_peak": float(e[i_pk]) if e.size else None,
        "q_end_Pa": float(q[-1]) if q.size else None,
        "reaches_target_with_equilibrium": bool(summary.get("completed")) and reached >= strain * (1 - 1e-6)
        and bool(ratio.size) and bool(np.all(ratio <= TOLERANCE * (1 + 1e-9))),
        "curve": {k: curve[k] for k in ("axial_strain", "deviatoric_stress", "volumetric_strain")},
        "per_step_iterations": its.tolist(),
        "per_step_residual_over_scale": ratio.tolist(),
        "steps_residual_above_tol": int(np.sum(ratio > TOLERANCE * (1 + 1e-9))),
        "per_step_kinetic_energy_over_work": [s.get("kinetic_energy_over_work") for s in steps],
        "loss_of_ellipticity_first_strain": (summary.get("loss_of_ellipticity") or {}).get("axial_strain"),
        "loss_of_ellipticity_steps": len(summary.get("loss_of_ellipticity_steps") or []),
        "kinetic_energy_over_work_max": max((s.get("kinetic_energy_over_work") or 0.0 for s in steps), default=None),
    }
    return rec


def noise(strain_at: float, relaxations: list[tuple[str, int]], grains: int | None, n_probe: int = 11,
          delta: float = 2.0e-5) -> list[dict]:
    """The RVE's P(ΔF) at a fine resolution near the peak (item 2 b/d): one RVE (the scene's
    packing) is driven to ``strain_at`` in committed 0.2 % steps of F = diag(1 + ε/2, 1 − ε) (about
    the smooth run's lateral strain), then probed (uncommitted) at ΔF_yy = −(0.2 % + k δ), k = 0 ..
    n_probe − 1, δ = the tangent's ε. Reported per relaxation: P_yy and P_xx of the probes, their
    roughness (rms of the second differences / √6: the white-noise amplitude that a smooth P(ΔF)
    would not have) against the force scale, and the forward-difference tangent's spread over the
    probes (D = ΔP_yy / δ between neighbours)."""
    from femdem_macro.rve_setup import rve_material

    out = []
    for relax, fixed in relaxations:
        d = scene_dict("smooth", "scene", 0.12, grains, 1, False)
        set_dotted(d, "solver.dem.relaxation", relax)
        set_dotted(d, "solver.dem.fixed_steps", fixed)
        scene = parse_scene(d, source="bench noise")
        with tempfile.TemporaryDirectory(prefix="femdem-noise-") as tmp:
            mat, backend = rve_material(scene, Path(tmp), 1, workers=0, store_url="", broker_url="", base_dir=ROOT)
            try:
                st = mat.initial_state(1)
                n_steps = int(round(strain_at / 2e-3))
                for k in range(1, n_steps + 1):
                    e = 2e-3 * k
                    F = np.array([[[1 + 0.5 * e, 0.0], [0.0, 1 - e]]])
                    r = mat.evaluate(F, st, tangent=False)
                    st = mat.commit(r.state)
                P = []
                for k in range(n_probe):
                    F = st.F.copy()
                    F[0, 0, 0] += 0.5 * 2e-3
                    F[0, 1, 1] -= 2e-3 + k * delta
                    P.append(np.asarray(mat.evaluate(F, st, tangent=False).P[0]))
            finally:
                backend.close()
        P = np.array(P)
        pyy, pxx = P[:, 1, 1], P[:, 0, 0]
        d2 = np.diff(pyy, 2)
        D = np.diff(pyy) / delta
        q_scale = float(np.abs(pyy - pxx).mean())
        out.append({"relaxation": relax, "fixed_steps": fixed, "strain_at": strain_at, "delta": delta,
                    "P_yy": pyy.tolist(), "P_xx": pxx.tolist(), "q_Pa": q_scale,
                    "roughness_Pa": float(np.sqrt(np.mean(d2 ** 2) / 6.0)),
                    "roughness_over_q": float(np.sqrt(np.mean(d2 ** 2) / 6.0) / q_scale),
                    "tangent_D_yy_Pa": {"median": float(np.median(D)), "min": float(D.min()), "max": float(D.max())}})
        print(f"noise {relax}/{fixed} at {100 * strain_at:.1f} %: q {q_scale:.4g} Pa, roughness "
              f"{out[-1]['roughness_Pa']:.3g} Pa ({100 * out[-1]['roughness_over_q']:.3f} % of q), "
              f"D_yy over the probes {D.min():.3g} .. {D.max():.3g} Pa (median {np.median(D):.3g})", flush=True)
    return out


def _versions() -> dict:
    try:
        commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    except OSError:
        commit = None
    import numba

    return {"python": platform.python_version(), "numpy": np.__version__, "numba": numba.__version__, "commit": commit,
            "machine": platform.machine(), "cpus": os.cpu_count()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", choices=("smooth", "frictional"))
    ap.add_argument("--methods", nargs="+", default=["scene"], choices=sorted(METHODS))
    ap.add_argument("--strain", type=float, default=0.12)
    ap.add_argument("--grains", type=int, default=100, help="RVE discs (2-8 mm); 0: the scene's 400 of 0.5-16 mm")
    ap.add_argument("--nx", type=int, default=1, help="elements per side")
    ap.add_argument("--share", action="store_true", help="mirror pair + share_histories (smooth case)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--noise", type=float, help="no run: probe one RVE's P(ΔF) near this axial strain")
    ap.add_argument("--keep", type=Path, help="keep the run folder here (one method)")
    ap.add_argument("--from-dir", type=Path, help="no run: summarise a run folder kept with --keep (one method)")
    a = ap.parse_args(argv)
    grains = a.grains or None
    size = f"{a.grains or 400}g-{a.nx}x{a.nx}{'-shared' if a.share else ''}"
    path = a.json or ROOT / "bench" / "results" / f"biaxial-path-following-{a.case}-{size}.json"
    doc = json.loads(path.read_text()) if path.exists() else {"records": {}}
    if a.noise:
        rec = {"probes": noise(a.noise, [("fixed", 500), ("fixed", 2000), ("tolerance", 100)], grains),
               "command": " ".join(["bench/biaxial_path_following.py", *(argv if argv is not None else sys.argv[1:])]),
               "versions": _versions(), "load_average": os.getloadavg(),
               "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        doc.setdefault("noise", {})[f"{a.noise:g}"] = rec
        path.write_text(json.dumps(doc, indent=1, default=float))
        return 0
    for m in a.methods:
        load0 = os.getloadavg()
        rec = measure(a.case, m, a.strain, grains, a.nx, a.share, keep=a.keep, from_dir=a.from_dir)
        if a.from_dir is not None:
            rec["summarised_from_kept_run"] = True
        rec.update(command=" ".join(["bench/biaxial_path_following.py", *(argv if argv is not None else sys.argv[1:])]),
                   versions=_versions(), load_average=[load0, os.getloadavg()],
                   date=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        doc["records"][m] = rec
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(doc, indent=1, default=float))
        it, itp = rec["iterations"], rec["iterations_through_peak"]
        print(f"{a.case} {size} {m}: reached {100 * rec['reached_axial_strain']:.2f} % (completed {rec['completed']}), "
              f"peak {rec['peak_q_Pa']:.4g} Pa at {100 * rec['strain_at_peak']:.2f} %, {rec['steps']} steps, "
              f"iterations {it['median']}/{it['max']} (through peak {itp['median']}/{itp['max']}), "
              f"{rec['cut_attempts']} cuts {rec['cut_reasons']}, {rec['rve_jobs']} RVE jobs, "
              f"{rec['cpu_s']:.0f} CPU-s ({rec['cpu_s_per_percent_strain']:.1f} per %), "
              f"max R/scale {rec['residual_over_scale_max']:.2e}, smallest step {rec['smallest_step_strain']:.2e}; "
              f"stop: {rec['stop']}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
