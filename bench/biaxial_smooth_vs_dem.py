"""Smooth two-scale biaxial against pure DEM: the experiments behind docs/validation.md, "Smooth ≡ DEM".

Runs in this process (``workers = 0``) from the repository root::

    .venv/bin/python bench/biaxial_smooth_vs_dem.py quick --nx 1 --strain-per-step 1e-6 --fixed 500
    .venv/bin/python bench/biaxial_smooth_vs_dem.py full --strain 0.02
    .venv/bin/python bench/biaxial_smooth_vs_dem.py full --strain 0.04 --resume tol1e-2 --figures docs/figures

``quick``: the sizes of ``reproduce_biaxial(quick=True)`` (100-grain RVEs of 2-8 mm); ``full``: the
scenes' 400-grain RVEs. Two pure DEM references, recorded every 0.025 % of axial strain to
max(3 %, ``--strain``): the scene's test (``loading.shear = "stress"``: shear *stress* held at
zero) and the same with ``loading.shear = "strain"`` (shear *strain* held at zero, the servo on
σ_xx only), what the quarter's symmetry conditions impose on the smooth case. Prints, against
each, max |q_two-scale − q_DEM| / q_peak,DEM over the common range and before the DEM peak, and
the difference at every macro step; run folders under ``--out`` (reused when present). Through
the peak the full run stops ("no convergence in 10 iterations" at 2.54 %); ``--resume`` continues
a copy of it from its checkpoint with other Newton settings.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from femdem_studies.reproduce.biaxial import CASES, QUICK, QUICK_DEM, QUICK_TWO, SCENES, compare_curves, scene_variant
from femdem_macro.runner import execute


def dem_reference(root: Path, quick: bool, shear_strain_free: bool = False, strain: float = 0.03) -> dict:
    """The pure DEM curve to ``max(strain, 3 %)``: the scene's test, or with ``loading.shear = "strain"``."""
    final = max(strain, 0.03)
    out = root / (("dem-shear-strain-free" if shear_strain_free else "dem") + ("" if final == 0.03 else f"-to{final:g}"))
    if not (out / "results.json").exists():
        over = {"loading.axial_strain": final, "loading.record_every": 2.5e-4, "output.vtk": False,
                "loading.shear": "strain" if shear_strain_free else "stress"}
        if quick:
            over = {**QUICK, **QUICK_DEM, **over}
        execute(scene_variant(SCENES / CASES["pure DEM"], over), out, workers=0, scene_path=SCENES / CASES["pure DEM"])
    return json.loads((out / "results.json").read_text())["curve"]


#: Newton settings a stopped run is resumed with (``--resume``): the tolerance raised to 1 % (as the
#: full study's runs were), or Broyden secant updates without the contact-network fallback.
RESUME = {"tol1e-2": {"solver.macro.tolerance": 1e-2},
          "secant": {"solver.macro.secant": True, "solver.macro.fallback_tangent": False}}


def _smooth_scene(quick: bool, over: dict, strain: float):
    o = {"output.vtk": False, "macro.displacements.2.uy": -0.1 * strain,  # the quarter is 0.1 m high
         "solver.macro.initial_increment": 0.002 / strain, "solver.macro.max_increment": 0.002 / strain}
    if quick:
        o = {**QUICK, **QUICK_TWO, **o}
    o.update(over)
    return scene_variant(SCENES / CASES["two-scale smooth"], o)


def smooth_run(root: Path, quick: bool, over: dict, tag: str, strain: float) -> tuple[dict, float]:
    out = root / tag
    cost = out / "cpu_seconds.json"
    if not (out / "results.json").exists():
        t0 = time.process_time()
        execute(_smooth_scene(quick, over, strain), out, workers=0, scene_path=SCENES / CASES["two-scale smooth"])
        cost.write_text(json.dumps(time.process_time() - t0))
    return json.loads((out / "results.json").read_text()), json.loads(cost.read_text())


def smooth_resume(root: Path, quick: bool, over: dict, tag: str, strain: float, how: str,
                  report_only: bool = False) -> tuple[dict, float]:
    """A copy of the run ``tag`` that stopped before ``strain`` (``root/resumed-HOW/TAG``: the store's
    run id is the folder's name), resumed from its checkpoint with the Newton settings ``RESUME[how]``.
    ``report_only``: no run, the record so far (``progress.json`` of a run still going or stopped)."""
    import shutil

    src, out = root / tag, root / f"resumed-{how}" / tag
    if not out.exists():
        shutil.copytree(src, out)
        (out / "results.json").rename(out / "results-stopped.json")
    cost = out / "cpu_seconds_resumed.json"
    if not (out / "results.json").exists() and not report_only:
        t0 = time.process_time()
        execute(_smooth_scene(quick, {**over, **RESUME[how]}, strain), out, workers=0, resume=True,
                scene_path=SCENES / CASES["two-scale smooth"])
        cost.write_text(json.dumps(time.process_time() - t0))
    done = out / "results.json"
    res = json.loads((done if done.exists() else out / "progress.json").read_text())
    return res, json.loads(cost.read_text()) if cost.exists() else float("nan")


def _dq_line(ref: dict, e, q) -> str:
    """q − q_ref at each strain, in % of the reference's peak."""
    dq = 100 * (np.asarray(q) - np.interp(e, ref["axial_strain"], ref["deviatoric_stress"])) / max(ref["deviatoric_stress"])
    return " ".join(f"{x:+.2f}@{100 * y:.2f}" for x, y in zip(dq, e) if 0 < y <= ref["axial_strain"][-1])


def _peak(c: dict) -> str:
    i = int(np.argmax(c["deviatoric_stress"]))
    return f"peak {c['deviatoric_stress'][i] / 1e3:.1f} kPa at {100 * c['axial_strain'][i]:.2f} %"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("size", choices=("quick", "full"))
    ap.add_argument("--nx", type=int, default=2, help="Q8 elements per side (the scenes: 2)")
    ap.add_argument("--strain-per-step", type=float, help="solver.dem.strain_per_step (default: the scene's)")
    ap.add_argument("--fixed", type=int, help="solver.dem.fixed_steps (default: the scene's)")
    ap.add_argument("--strain", type=float, default=0.014, help="final axial strain, in 0.2 %% steps")
    ap.add_argument("--dem-only", action="store_true", help="only the two DEM references")
    ap.add_argument("--resume", choices=sorted(RESUME), help="resume a run stopped before --strain with these "
                    "Newton settings (tol1e-2: tolerance 1 %%; secant: Broyden updates, no fallback)")
    ap.add_argument("--report-only", action="store_true", help="with --resume: report the resumed run so far")
    ap.add_argument("--figures", type=Path, help="write the q and ε_v figures of the run and both references here")
    ap.add_argument("--out", type=Path, default=Path("out/biaxial-smooth-vs-dem"))
    a = ap.parse_args(argv)
    root = a.out / a.size
    quick = a.size == "quick"
    refs = {"shear stress 0": dem_reference(root, quick, False, a.strain),
            "shear strain 0": dem_reference(root, quick, True, a.strain)}
    for name, ref in refs.items():
        print(f"DEM reference, {name}: {_peak(ref)}")
    stress, strain = refs["shear stress 0"], refs["shear strain 0"]
    print("DEM shear strain 0 minus shear stress 0 [% of the latter's peak] @ axial strain [%]:",
          _dq_line(stress, strain["axial_strain"][::4], strain["deviatoric_stress"][::4]))
    if a.dem_only:
        return 0
    over = {"macro.mesh.nx": a.nx, "macro.mesh.ny": a.nx}
    if a.strain_per_step:
        over["solver.dem.strain_per_step"] = a.strain_per_step
    if a.fixed:
        over["solver.dem.fixed_steps"] = a.fixed
    tag = f"smooth-nx{a.nx}-sps{a.strain_per_step or 'scene'}-fixed{a.fixed or 'scene'}-to{a.strain:g}"
    res, cpu = smooth_run(root, quick, over, tag, a.strain)
    if a.resume and res["curve"]["axial_strain"][-1] < a.strain - 1e-9:
        print(f"{tag}: stopped at {100 * res['curve']['axial_strain'][-1]:.2f} % ({cpu:.1f} CPU-s): "
              f"{((res.get('summary') or {}).get('stop') or {}).get('reason')}; resumed with {RESUME[a.resume]}")
        res, cpu = smooth_resume(root, quick, over, tag, a.strain, a.resume, a.report_only)
        tag = f"resumed-{a.resume}/{tag}"
    c = res["curve"]
    print(f"{tag}: {_peak(c)}, reached {100 * c['axial_strain'][-1]:.2f} %, {cpu:.1f} CPU-s, "
          f"{len(res['steps'])} steps, Newton iterations {[s['newton_iterations'] for s in res['steps']]}")
    for name, ref in refs.items():
        d = compare_curves(ref, c)
        print(f"  against DEM with {name}: max |dq|/q_peak {100 * d['max_dq_over_peak']:.2f} % over "
              f"{100 * d['strain_range'][0]:.2f}-{100 * d['strain_range'][1]:.2f} % (before the DEM peak "
              f"{100 * d['max_dq_over_peak_prepeak']:.2f} %), max |d eps_v| {d['max_dev_abs']:.2e}")
        print("    q - q_DEM [% of peak] @ axial strain [%]:", _dq_line(ref, c["axial_strain"], c["deviatoric_stress"]))
    if a.figures:
        from femdem_studies.reproduce.biaxial import DEM_ZERO_SHEAR_STRAIN, plot_biaxial

        figs = plot_biaxial({"pure DEM": stress, "two-scale smooth": c, DEM_ZERO_SHEAR_STRAIN: strain}, a.figures,
                            stem=f"biaxial-smooth-vs-dem-{a.size}")
        print("figures:", " ".join(str(f) for f in figs))
    # how homogeneous the smooth case stays: the spread of F_yy over the Gauss points at each step
    spread = [(s["axial_strain"], float(np.ptp(np.asarray(s["gauss"]["F"])[:, 1, 1])))
              for s in res["steps"] if s.get("gauss")]
    print("  Gauss-point spread max - min of F_yy @ axial strain [%]:",
          " ".join(f"{x:.1e}@{100 * e:.2f}" for e, x in spread))
    return 0


if __name__ == "__main__":
    sys.exit(main())
