"""How reproducible is the pure DEM biaxial curve itself? The floor under "smooth ≡ DEM within 1 %".

The issue-6 criterion compares the smooth two-scale curve with ONE pure DEM run over the whole
curve. A DEM assembly is chaotic: a difference in the last bits grows until the trajectories part.
This study runs the scene's pure DEM test (``scenes/biaxial-dem.toml``, 400 grains, the same prepared
packing, seed 1) several times with perturbations far below any physical or measurable meaning and
reports, against the unperturbed run, max |Δq| / q_peak before the peak and over the whole curve:

* ``reference, repeated``: the same scene run again (the DEM is deterministic: 0 expected);
* ``sigma0*(1±1e-9)``: the lateral stress held by the servo, ±10⁻⁴ Pa of 10⁵ Pa;
* ``rate*(1±1e-6)``: the axial strain per DEM step (the curves are compared at equal strain);
* ``shear=strain``: the variant the quarter's symmetry conditions impose (shear strain held at zero
  instead of shear stress; not a tiny perturbation, listed for scale), and the same four
  perturbations of it, compared with it (the reference of the mirror-pair two-scale runs).

Run from the repository root (the runs go to ``--out``, reused when present; about 1 min each)::

    .venv/bin/python bench/biaxial_dem_reproducibility.py --strain 0.05

Writes ``bench/results/biaxial-dem-reproducibility.json``. ``--compare RUN/results.json`` also
measures a two-scale curve against the envelope (min, max at each strain) of a family's five runs
(the reference and its four perturbations; ``--family strain`` for the shear-strain-0 family, the
mirror pair's): how far, in % of the family reference's peak, it lies outside the envelope.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from femdem_studies.reproduce.biaxial import CASES, SCENES, compare_curves, scene_variant
from femdem_macro.runner import execute

BASE = {"lateral_stress": 1.0e5, "strain_per_step": 5.0e-8}

_PERTURB = {
    "sigma0*(1+1e-9)": {"loading.lateral_stress": BASE["lateral_stress"] * (1 + 1e-9)},
    "sigma0*(1-1e-9)": {"loading.lateral_stress": BASE["lateral_stress"] * (1 - 1e-9)},
    "rate*(1+1e-6)": {"loading.strain_per_step": BASE["strain_per_step"] * (1 + 1e-6)},
    "rate*(1-1e-6)": {"loading.strain_per_step": BASE["strain_per_step"] * (1 - 1e-6)},
}
#: name -> (overrides, name of the run it is compared with)
VARIANTS = {
    "reference": ({}, None),
    "reference, repeated": ({}, "reference"),  # the same scene again: the DEM is deterministic (bitwise)
    **{k: (v, "reference") for k, v in _PERTURB.items()},
    "shear=strain": ({"loading.shear": "strain"}, "reference"),
    **{f"shear=strain, {k}": ({"loading.shear": "strain", **v}, "shear=strain") for k, v in _PERTURB.items()},
}


def run_variant(name: str, over: dict, root: Path, strain: float) -> tuple[str, dict, float]:
    """The curve of one variant (its run folder reused when present) and the run's wall time [s]."""
    out = root / "".join(ch if ch.isalnum() or ch in "+-." else "_" for ch in name)
    t0 = time.perf_counter()
    if not (out / "results.json").exists():
        o = {"loading.axial_strain": strain, "loading.record_every": 2.5e-4, "output.vtk": False, **over}
        path = SCENES / CASES["pure DEM"]
        execute(scene_variant(path, o), out, workers=0, scene_path=path)
    return name, json.loads((out / "results.json").read_text())["curve"], time.perf_counter() - t0


def envelope_distance(family: list[dict], curve: dict) -> dict:
    """How far ``curve`` lies outside the envelope of the ``family`` curves (family[0] the reference),
    at ``curve``'s strains within the family's common range, relative to the reference's peak."""
    e0 = min(float(np.max(c["axial_strain"])) for c in family)
    e = np.asarray(curve["axial_strain"], dtype=float)
    q = np.asarray(curve["deviatoric_stress"], dtype=float)
    m = (e > 0) & (e <= e0)
    e, q = e[m], q[m]
    Q = np.array([np.interp(e, c["axial_strain"], c["deviatoric_stress"]) for c in family])
    lo, hi = Q.min(axis=0), Q.max(axis=0)
    peak = float(np.max(family[0]["deviatoric_stress"]))
    out = np.maximum(lo - q, 0.0) + np.maximum(q - hi, 0.0)
    pre = e <= float(np.asarray(family[0]["axial_strain"])[int(np.argmax(family[0]["deviatoric_stress"]))])
    worst = int(np.argmax(out)) if out.size else 0
    return {"points": int(e.size), "inside": int((out == 0).sum()),
            "max_outside_over_peak": float(out.max() / peak) if out.size else float("nan"),
            "max_outside_over_peak_prepeak": float(out[pre].max() / peak) if pre.any() else float("nan"),
            "worst_at_strain": float(e[worst]) if out.size else None,
            "envelope_width_over_peak_max": float((hi - lo).max() / peak) if out.size else float("nan"),
            "strain_range": [float(e.min()), float(e.max())] if e.size else None}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strain", type=float, default=0.05, help="final axial strain [-]")
    ap.add_argument("--out", type=Path, default=Path("out/biaxial-dem-reproducibility"))
    ap.add_argument("--jobs", type=int, default=2, help="runs in parallel")
    ap.add_argument("--result", type=Path, default=Path("bench/results/biaxial-dem-reproducibility.json"))
    ap.add_argument("--compare", type=Path, action="append", default=[],
                    help="a two-scale run's results.json to measure against the envelope (repeatable)")
    ap.add_argument("--family", choices=("stress", "strain"), default="strain",
                    help="the envelope: the shear-stress-0 (scene) or the shear-strain-0 runs")
    a = ap.parse_args(argv)
    with ProcessPoolExecutor(a.jobs) as ex:
        done = list(ex.map(run_variant, VARIANTS, [o for o, _ in VARIANTS.values()], [a.out] * len(VARIANTS),
                           [a.strain] * len(VARIANTS)))
    curves = {n: c for n, c, _ in done}
    q = np.asarray(curves["reference"]["deviatoric_stress"], dtype=float)
    e = np.asarray(curves["reference"]["axial_strain"], dtype=float)
    report = {"date": time.strftime("%Y-%m-%d"), "strain": a.strain, "host": platform.processor() or platform.machine(),
              "reference_peak": {"q_Pa": float(q.max()), "axial_strain": float(e[int(np.argmax(q))])},
              "wall_s": {n: round(t, 1) for n, _, t in done}, "variants": {}}
    print(f"reference: q_peak {q.max() / 1e3:.1f} kPa at {100 * e[int(np.argmax(q))]:.2f} %")
    for name, c in curves.items():
        against = VARIANTS[name][1]
        if against is None:
            continue
        ref = curves[against]
        q = np.asarray(ref["deviatoric_stress"], dtype=float)
        e = np.asarray(ref["axial_strain"], dtype=float)
        cmp = {"against": against, **compare_curves(ref, c)}
        qc = np.asarray(c["deviatoric_stress"], dtype=float)
        ec = np.asarray(c["axial_strain"], dtype=float)
        # first strain at which the curves part by more than 1 % of the reference peak
        dq = np.abs(qc - np.interp(ec, e, q)) / q.max()
        parted = ec[dq > 0.01]
        cmp.update(peak_q_Pa=float(qc.max()), peak_strain=float(ec[int(np.argmax(qc))]),
                   first_strain_over_1pct=float(parted.min()) if parted.size else None)
        report["variants"][name] = cmp
        print(f"{name:34s} max|dq|/q_peak {100 * cmp['max_dq_over_peak']:.2f} % (before the peak "
              f"{100 * cmp['max_dq_over_peak_prepeak']:.2f} %), peak {qc.max() / 1e3:.1f} kPa at "
              f"{100 * cmp['peak_strain']:.2f} %, first > 1 % at "
              f"{'-' if not parted.size else f'{100 * parted.min():.2f} %'}")
    if a.compare:
        prefix = "" if a.family == "stress" else "shear=strain, "
        ref_name = "reference" if a.family == "stress" else "shear=strain"
        family = [curves[ref_name], *(curves[prefix + k] for k in _PERTURB)]
        report["compared"] = {}
        for path in a.compare:
            d = envelope_distance(family, json.loads(path.read_text())["curve"])
            report["compared"][str(path)] = {"family": a.family, **d}
            print(f"{path}: outside the {a.family} family's envelope by at most "
                  f"{100 * d['max_outside_over_peak']:.2f} % of its peak ({100 * d['max_outside_over_peak_prepeak']:.2f} % "
                  f"before the peak; worst at {100 * d['worst_at_strain']:.2f} %), {d['inside']} of {d['points']} "
                  f"points inside; envelope up to {100 * d['envelope_width_over_peak_max']:.1f} % wide")
    a.result.parent.mkdir(parents=True, exist_ok=True)
    a.result.write_text(json.dumps(report, indent=1))
    print(f"results: {a.result}")
    return report


if __name__ == "__main__":
    main()
