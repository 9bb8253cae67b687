"""Smooth two-scale biaxial with mirror-pair RVEs (``macro.material.mirror_pair = true``) against pure DEM.

Each Gauss point's material is its RVE and the RVE's mirror image about the x axis under the same
F (materials/mirror_pair.py): orthotropic about x and y, as the quarter's symmetry conditions
presume, so the smooth case should stay homogeneous and follow the pure DEM test with the shear
*strain* held at zero (``loading.shear = "strain"``, the pair's own DEM test: under a diagonal F
the pair's P is the RVE's with P_xy = P_yx = 0). Runs in this process (``workers = 0``) from the
repository root, reusing ``bench/biaxial_smooth_vs_dem.py`` (its run folders, its DEM references)::

    nice -n 19 .venv/bin/python bench/biaxial_mirror_pair.py full --strain 0.04
    nice -n 19 .venv/bin/python bench/biaxial_mirror_pair.py quick --strain 0.04
    nice -n 19 .venv/bin/python bench/biaxial_mirror_pair.py full --strain 0.04 --resume tol1e-2
    nice -n 19 .venv/bin/python bench/biaxial_mirror_pair.py full --strain 0.05 --share

Prints max |q_two-scale − q_DEM| / q_peak,DEM over the whole common range and up to the DEM peak
(against both DEM references), the spread (max − min) over the Gauss points of F_yy and of F_xy,
F_yx at a few strains, Newton iterations per step, cut attempts, where the run stops, wall and CPU
seconds; ``--json`` writes them to a file.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from biaxial_smooth_vs_dem import RESUME, _dq_line, _peak, dem_reference, smooth_resume, smooth_run  # noqa: E402
from femdem_studies.reproduce.biaxial import compare_curves  # noqa: E402

#: strains [-] at which the Gauss points' spread is printed (the nearest converged step)
SPREAD_AT = (0.008, 0.016, 0.02, 0.024, 0.028, 0.032, 0.036, 0.04)


def spreads(res: dict) -> list[dict]:
    """Per converged step: axial strain, max − min over the Gauss points of F_yy, F_xy, F_yx, and the
    mean of ½(F_xy + F_yx)."""
    out = []
    for s in res["steps"]:
        if not s.get("gauss"):
            continue
        F = np.asarray(s["gauss"]["F"])
        out.append({"axial_strain": s["axial_strain"], "F_yy": float(np.ptp(F[:, 1, 1])),
                    "F_xy": float(np.ptp(F[:, 0, 1])), "F_yx": float(np.ptp(F[:, 1, 0])),
                    "mean_shear": float(np.mean(0.5 * (F[:, 0, 1] + F[:, 1, 0])))})
    return out


def newton_record(res: dict) -> dict:
    steps = res["steps"]
    summary = res.get("summary") or {}
    return {"steps": len(steps), "newton_iterations": [s["newton_iterations"] for s in steps],
            "cut_attempts": int(sum(len(s.get("failed_attempts") or []) for s in steps)),
            "cut_attempts_at": [round(100 * s["axial_strain"], 3) for s in steps for _ in (s.get("failed_attempts") or [])],
            "rve_jobs": summary.get("rve_jobs"), "mirror_pair": summary.get("mirror_pair"),
            "completed": summary.get("completed"), "stop": summary.get("stop"),
            "reached_axial_strain": res["curve"]["axial_strain"][-1]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("size", choices=("quick", "full"))
    ap.add_argument("--strain", type=float, default=0.04, help="final axial strain, in 0.2 %% steps")
    ap.add_argument("--out", type=Path, default=Path("out/biaxial-smooth-vs-dem"))
    ap.add_argument("--json", type=Path, help="write the numbers here")
    ap.add_argument("--report-only", action="store_true", help="no run: report the run's progress.json so far")
    ap.add_argument("--share", action="store_true",
                    help="macro.material.share_histories: points (and mirror copies) of one history share one RVE run")
    ap.add_argument("--resume", choices=sorted(RESUME), help="resume a run stopped before --strain with these "
                    "Newton settings (bench/biaxial_smooth_vs_dem.py's: tol1e-2, secant)")
    a = ap.parse_args(argv)
    root = a.out / a.size
    quick = a.size == "quick"
    refs = {"shear strain 0": dem_reference(root, quick, True, a.strain),
            "shear stress 0": dem_reference(root, quick, False, a.strain)}
    for name, ref in refs.items():
        print(f"DEM reference, {name}: {_peak(ref)}")
    tag = f"mirror-pair{'-shared' if a.share else ''}-to{a.strain:g}"
    over = {"macro.material.model": "rve", "macro.material.mirror_pair": True,
            **({"macro.material.share_histories": True} if a.share else {})}
    wall_file = root / tag / "wall_seconds.json"
    t0 = time.perf_counter()
    ran = not (root / tag / "results.json").exists()
    if a.report_only and ran:  # the run still going (or killed): its record so far
        res, cpu = json.loads((root / tag / "progress.json").read_text()), float("nan")
        res["summary"] = {"stop": {"reason": "(report of progress.json: run not finished)"}}
    else:
        res, cpu = smooth_run(root, quick, over,
                              tag, a.strain)
        if ran:
            wall_file.write_text(json.dumps(time.perf_counter() - t0))
    wall = json.loads(wall_file.read_text()) if wall_file.exists() else float("nan")
    first = None
    if a.resume and res["curve"]["axial_strain"][-1] < a.strain - 1e-9:
        first = {"cpu_s": cpu, "wall_s": wall, **newton_record(res)}
        print(f"{tag}: stopped at {100 * res['curve']['axial_strain'][-1]:.2f} % ({cpu:.1f} CPU-s): "
              f"{((res.get('summary') or {}).get('stop') or {}).get('reason')}; resumed with {RESUME[a.resume]}")
        t0 = time.perf_counter()
        res, cpu = smooth_resume(root, quick, over,
                                 tag, a.strain, a.resume, a.report_only)
        tag = f"resumed-{a.resume}/{tag}"
        wall_file = root / tag / "wall_seconds_resumed.json"
        if not a.report_only and not wall_file.exists():
            wall_file.write_text(json.dumps(time.perf_counter() - t0))
        wall = json.loads(wall_file.read_text()) if wall_file.exists() else float("nan")
        if a.report_only and "summary" not in res:
            res["summary"] = {"stop": {"reason": "(report of progress.json: run not finished)"}}
    c = res["curve"]
    rec = {"size": a.size, "tag": tag, "cpu_s": cpu, "wall_s": wall, "peak": _peak(c), **newton_record(res),
           "against": {}, "spread": spreads(res), "before_resume": first}
    print(f"{tag}: {_peak(c)}, reached {100 * c['axial_strain'][-1]:.2f} %, {cpu:.1f} CPU-s, {wall:.1f} s wall, "
          f"{rec['steps']} steps, Newton iterations {rec['newton_iterations']}, {rec['cut_attempts']} cut attempts "
          f"(at {rec['cut_attempts_at']} %), stop: {(rec['stop'] or {}).get('reason')}")
    for name, ref in refs.items():
        d = compare_curves(ref, c)
        rec["against"][name] = {**d, "dem_peak": _peak(ref)}
        print(f"  against DEM with {name}: max |dq|/q_peak {100 * d['max_dq_over_peak']:.2f} % over "
              f"{100 * d['strain_range'][0]:.2f}-{100 * d['strain_range'][1]:.2f} % (up to the DEM peak "
              f"{100 * d['max_dq_over_peak_prepeak']:.2f} %), max |d eps_v| {d['max_dev_abs']:.2e}")
        print("    q - q_DEM [% of peak] @ axial strain [%]:", _dq_line(ref, c["axial_strain"], c["deviatoric_stress"]))
    sp = rec["spread"]
    print("  Gauss-point spread (max - min) at axial strain:")
    for e in SPREAD_AT:
        if sp and min(abs(s["axial_strain"] - e) for s in sp) < 1.5e-3:
            s = min(sp, key=lambda s: abs(s["axial_strain"] - e))
            print(f"    {100 * s['axial_strain']:.2f} %: F_yy {s['F_yy']:.2e}, F_xy {s['F_xy']:.2e}, "
                  f"F_yx {s['F_yx']:.2e}, mean (F_xy + F_yx)/2 {s['mean_shear']:+.2e}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(rec, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
