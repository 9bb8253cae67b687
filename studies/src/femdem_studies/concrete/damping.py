"""Cundall local (non-viscous) damping in the bounded concrete specimens (issue #7, paper §4).

Nitka & Tejchman's YADE concrete models damp the translational and rotational accelerations with a
local coefficient alpha of about 0.08 (``f_i <- f_i - alpha |f_i| sign(v_i)``, per component,
:mod:`femdem_rve.specimen.kernel`), on top of which our specimens keep their normal dashpot
(``viscous_zeta`` = 0.2).  This study runs the reduced specimens of ``femdem reproduce concrete``
(d_min = 4 mm by default; its specimen, parameters and set-up, as
:func:`femdem_studies.concrete.cases.uniaxial_case`, with the DemParams overrides ``local_damping`` /
``local_alpha``, and 20000 records so that the drop can be timed in wave transits) for each alpha and
platen velocity, run to the final strain (no early stop, so that the stress at 1.5 and 2 times the peak
strain exists), and measures the post-peak branch (:func:`femdem_studies.concrete.softening.post_peak_branch`),
the first drop (:func:`first_drop`: its depth and its duration in wave transits), the stress at
multiples of the peak strain (:func:`stress_at_strain_multiples`), the kinetic energy / platen work up
to failure (:func:`failure_energetics`), the crack orientation and the CPU time.

:func:`scene_case` runs a full-grading scene (``scenes/concrete-*.toml`` as is, d_min = 0.5 mm, its
``solver.dem.dt_safety`` = 0.5 against the study's 0.2) with local damping switched on in memory, 4000
records and a stop at 0.1 of the peak (the scene files are not changed).

Result (2026-12-16, bench/results/concrete-damping-*-2026-12-16.json): local damping does not give a
gradual compression branch at quasi-static rates.  At d_min = 4 mm the peak is unchanged (13.90 MPa at
0.25 and 2.5 mm/s for alpha = 0 to 0.2) and the first drop is as sudden (0.9 -> 0.6 of the peak in 4-10
wave transits, to 0.5-0.65 of the peak, then re-loading); alpha only lowers the kinetic energy released
(E_kin/W 0.33 -> 0.08-0.17).  At the full grading alpha = 0.08 raises f_c by 8-9 % (14.4 -> 15.6 MPa at
2.5 mm/s, 14.2 -> 15.5 at 25 mm/s) and makes the drop deeper (first dip 0.53 -> 0.13 of the peak); at
0.25 mm/s it gives 14.9 MPa, so part of that rise is a rate effect of the damping; tension is unchanged
within 1 %.

Run (results ``<results>/concrete-damping-<tag>-<date>.json``: ``out/concrete`` by default, ``--out DIR``,
or ``--docs`` for ``bench/results``)::

    .venv/bin/python -m femdem_studies.concrete.damping --modes compression --alphas 0,0.05,0.08,0.2 \\
        --velocities 0.025,0.0025,0.00025 [--d-min 0.004] [--tag 4mm-compression]
    .venv/bin/python -m femdem_studies.concrete.damping --modes tension --alphas 0,0.08,0.2 \\
        --velocities 0.025,0.0025,0.00025 --tag 4mm-tension
    .venv/bin/python -m femdem_studies.concrete.damping --scene scenes/concrete-compression.toml --alphas 0.08,0 \\
        --velocities 0.025 --tag full-compression        (also 0.0025: -v2.5; tension: concrete-tension.toml)
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

from femdem_macro.run_record import write_study_json
from femdem_protocol.scene import parse_scene
from femdem_rve.runs.specimen import run_specimen_scene

from ..paths import output_dirs
from .cases import (
    BASE,
    GAMMA,
    SIZE,
    STRESS_SCALE,
    after_peak,
    parse_floats,
    prepared_specimen,
    public_fields,
    uniaxial_case,
)
from .softening import curve_energetics, post_peak_branch

__all__ = [
    "ALPHAS",
    "VELOCITIES",
    "damping_case",
    "damping_study",
    "failure_energetics",
    "main",
    "first_drop",
    "first_peak",
    "markdown_table",
    "scene_case",
    "stress_at_strain_multiples",
]

ALPHAS = (0.0, 0.05, 0.08, 0.2)
VELOCITIES = (2.5e-2, 2.5e-3, 2.5e-4)  # platen velocities [m/s]


def stress_at_strain_multiples(strain: np.ndarray, stress: np.ndarray, multiples=(1.5, 2.0)) -> dict:
    """``|stress|`` / peak [-] at each multiple ``m`` of the peak strain (magnitudes; the first peak,
    :func:`first_peak`), linearly interpolated on the records after the peak; NaN when the curve ends
    before ``m`` times the peak strain.  Keys ``"1.5"``, ``"2"`` (``f"{m:g}"``)."""
    s = np.abs(np.asarray(stress, float))
    e = np.abs(np.asarray(strain, float))
    out: dict = {}
    if len(s) == 0:
        return {f"{m:g}": float("nan") for m in multiples}
    i = first_peak(s)
    pk, ep = s[i], e[i]
    es, ss = e[i:], s[i:]
    for m in multiples:
        target = m * ep
        j = np.nonzero(es >= target)[0]
        if len(j) == 0 or pk <= 0:
            out[f"{m:g}"] = float("nan")
            continue
        k = int(j[0])
        if k == 0 or es[k] == es[k - 1]:
            out[f"{m:g}"] = float(ss[k] / pk)
        else:
            w = (target - es[k - 1]) / (es[k] - es[k - 1])
            out[f"{m:g}"] = float(((1 - w) * ss[k - 1] + w * ss[k]) / pk)
    return out


def failure_energetics(res, mode: str, lo: float = 0.3) -> dict:
    """Up to failure = the first record after the (first, :func:`first_peak`) peak where ``|stress|``
    fell below ``lo`` times the peak (the last record when never): ``kinetic_fail`` = the largest
    kinetic energy [J/m] up to it, ``work_fail`` = width·height·|∫σ dε| up to it [J/m]
    (:data:`femdem_studies.concrete.cases.SIZE`), their ratio ``ke_over_work`` [-], ``fail_index``
    and ``strain_fail`` (magnitude) [-]."""
    w, h = SIZE[mode]
    s = np.abs(res.stress)
    i = first_peak(s)
    below = np.nonzero(s[i:] < lo * s[i])[0]
    end = i + int(below[0]) if len(below) else len(s) - 1
    ke = float(np.max(res.kinetic[: end + 1]))
    work = float(w * h * abs(np.trapezoid(res.stress[: end + 1], res.strain[: end + 1])))
    return {
        "kinetic_fail": ke,
        "work_fail": work,
        "ke_over_work": ke / work if work > 0 else float("nan"),
        "fail_index": end,
        "strain_fail": float(abs(res.strain[end])),
    }


def first_peak(stress: np.ndarray, lo: float = 0.6) -> int:
    """Index of the first peak of ``|stress|``: the largest value before the stress first falls below ``lo``
    times its running maximum, once that maximum reached half the global one (the global maximum when it
    never does).  A curve that hardens again after a
    first collapse (a second load path) may have its global maximum later; this is the failure peak."""
    s = np.abs(np.asarray(stress, float))
    if len(s) == 0:
        return 0
    run = np.maximum.accumulate(s)
    fall = np.nonzero((s < lo * run) & (run >= 0.5 * s.max()))[0]  # not the start-up transient
    end = int(fall[0]) if len(fall) else len(s)
    return int(np.argmax(s[:end]))


def first_drop(
    res, height: float, rho: float, hi: float = 0.9, lo: float = 0.6, rise: float = 0.05, peak_index: int | None = None
) -> dict:
    """The first stress drop after the peak of a :class:`femdem_rve.specimen.UniaxialResult` (magnitudes):
    ``dip`` = the running minimum of ``|stress|`` / peak when it first rises again by more than ``rise``
    times the peak (the lowest value of the whole post-peak when it never does) [-], ``drop_transits`` =
    the time from the last record at or above ``hi`` times the peak to the first record below ``lo`` times
    it, in elastic wave transits ``height / sqrt(E_sec / rho)`` (``E_sec`` = peak / strain at peak;
    ``height`` [m], ``rho`` the scaled density [kg/m³]; NaN when it never falls below ``lo``) [-], and
    ``drop_steps`` the same in steps; bounded below by the record spacing.  The peak is the record
    ``peak_index`` (default: the first peak, :func:`first_peak`)."""
    s = np.abs(np.asarray(res.stress, float))
    e = np.abs(np.asarray(res.strain, float))
    i = first_peak(s, lo) if peak_index is None else int(peak_index)
    pk, ep = s[i], max(e[i], 1e-30)
    post = s[i:]
    run = np.minimum.accumulate(post)
    up = np.nonzero(post - run > rise * pk)[0]
    dip = float(run[up[0]] / pk) if len(up) else float(run[-1] / pk)
    below = np.nonzero(post < lo * pk)[0]
    transit_s = height / np.sqrt(pk / ep / rho)
    if len(below):
        k = int(below[0])
        above = np.nonzero(post[:k] >= hi * pk)[0]
        j = int(above[-1]) if len(above) else 0
        steps = int(res.step[i + k] - res.step[i + j])
        tr = steps * res.dt / transit_s
    else:
        steps, tr = -1, float("nan")
    return {
        "dip": dip,
        "drop_transits": float(tr),
        "drop_steps": steps,
        "transit_s": float(transit_s),
        "record_transits": float((res.step[1] - res.step[0]) * res.dt / transit_s) if len(res.step) > 1 else 0.0,
    }


def damping_case(
    mode: str,
    alpha: float,
    velocity: float,
    d_min: float = 4e-3,
    seed: int = 1,
    stop_fraction: float | None = None,
    n_records: int = 20000,
) -> dict:
    """One uniaxial test of ``femdem reproduce concrete``'s reduced specimen (square in compression, dog-bone
    in tension: its specimen, parameters and set-up, :func:`femdem_studies.concrete.cases.uniaxial_case`)
    with local damping ``alpha`` [-] (0: off, today's specimens) at the platen ``velocity`` [m/s], run to the
    final strain (``stop_fraction`` None) with ``n_records`` records (fine enough to time the drop in wave
    transits).  Returns ``peak_stress`` [Pa], ``strain_at_peak`` [-], ``crack`` (orientation of the bonds
    broken at failure), ``alpha``, ``steps``, ``cpu_s`` [s] (process time of the run, the specimen's
    preparation excluded), the measures of :func:`femdem_studies.concrete.softening.curve_energetics`,
    :func:`femdem_studies.concrete.cases.after_peak`, :func:`failure_energetics`, :func:`first_drop` and
    ``at_peak_strain`` (:func:`stress_at_strain_multiples`); ``"_res"`` holds the result."""
    if not (np.isfinite(alpha) and 0.0 <= alpha < 1.0):
        raise ValueError(f"alpha: local damping coefficient must be in [0, 1), got {alpha!r}")
    if not (np.isfinite(velocity) and velocity > 0):
        raise ValueError(f"velocity: must be > 0 m/s, got {velocity!r}")
    comp = mode == "compression"
    kw = {"local_damping": True, "local_alpha": float(alpha)} if alpha > 0 else {}
    spec = prepared_specimen(comp, d_min, 16e-3, GAMMA, seed)  # prepared (and cached) outside the timing
    t0 = time.process_time()
    case = uniaxial_case(
        mode, d_min, velocity=velocity, seed=seed, keep=True, stop_fraction=stop_fraction, n_records=n_records, **kw
    )
    res = case["_res"]
    c = {k: case[k] for k in ("peak_stress", "strain_at_peak", "final_stress", "finite", "kinetic_max") if k in case}
    c["cpu_s"] = time.process_time() - t0
    c.update(
        mode=mode,
        alpha=float(alpha),
        velocity=velocity,
        d_min=d_min,
        seed=seed,
        n=spec.info["n"],
        bonds=spec.info["bonds"],
        steps=res.steps,
        dt=res.dt,
        crack=case["crack"],
    )
    c.update(curve_energetics(res, mode))
    c.update(after_peak(res))
    c.update(failure_energetics(res, mode))
    c.update(first_drop(res, SIZE[mode][1], BASE["density"] * STRESS_SCALE))
    i1 = first_peak(res.stress)
    c["first_peak_stress"] = float(abs(res.stress[i1]))
    c["first_peak_strain"] = float(abs(res.strain[i1]))
    c["at_peak_strain"] = stress_at_strain_multiples(res.strain, res.stress)
    c["broken_total"] = int(np.sum(~res.alive))
    c["_res"] = res
    return c


def damping_study(
    modes=("compression",),
    alphas=ALPHAS,
    velocities=VELOCITIES,
    d_min: float = 4e-3,
    seed: int = 1,
    curves: bool = True,
) -> dict:
    """:func:`damping_case` for every mode × velocity × alpha; ``{"cases": [...], "d_min", "seed",
    "total_s"}`` (each case without its arrays; with ``curves`` also ``"curve"``: strain, stress [Pa] and
    kinetic energy [J/m] of the records up to 0.05 of the peak, at most about 2000 of them, for the plots)."""
    t0 = time.perf_counter()
    out: dict = {"d_min": d_min, "seed": seed, "cases": []}
    for mode in modes:
        for v in velocities:
            for a in alphas:
                c = damping_case(mode, a, v, d_min, seed)
                res = c["_res"]
                q = public_fields(c)
                if curves:
                    s = np.abs(res.stress)
                    i = int(np.argmax(s))
                    below = np.nonzero(s[i:] < 0.05 * s[i])[0]
                    end = i + int(below[0]) + 1 if len(below) else len(s)
                    sl = slice(0, end, max(1, end // 2000))
                    q["curve"] = {
                        "strain": res.strain[sl].tolist(),
                        "stress": res.stress[sl].tolist(),
                        "kinetic": res.kinetic[sl].tolist(),
                    }
                out["cases"].append(q)
                print(_row(q), flush=True)
    out["total_s"] = time.perf_counter() - t0
    return out


def scene_case(
    path: Path,
    alpha: float,
    velocity: float | None = None,
    out_dir: Path | None = None,
    stop_fraction: float | None = 0.1,
    records: int = 4000,
) -> dict:
    """Run the scene at ``path`` (a uniaxial-platen scene) with local damping ``alpha`` (0: as is), at
    ``velocity`` [m/s] (None: the scene's) and ``stop_fraction`` (stop once below this fraction of the
    peak; the scenes' 0.5 stops before the 0.3 end of the branch measure) and ``records`` (curve points),
    changed in memory only; returns :func:`femdem_rve.runs.specimen.run_specimen_scene`'s summary plus the
    branch measures of :func:`damping_case` and ``cpu_s`` [s] (preparation included).  The record steps
    for :func:`first_drop` are recovered from the platen strain (``|strain| height / (velocity dt)``, the
    platen moves ``velocity dt`` a step; ``height`` of :data:`femdem_studies.concrete.cases.SIZE`)."""
    data = tomllib.loads(Path(path).read_text())
    if alpha > 0:
        data.setdefault("physics", {})["local_damping"] = True
        data.setdefault("material", {}).setdefault("damping", {})["local"] = float(alpha)
    if velocity is not None:
        data["loading"]["velocity"] = float(velocity)
    data["loading"]["stop_fraction"] = 0.0 if stop_fraction is None else float(stop_fraction)
    data["loading"]["records"] = int(records)
    data.setdefault("output", {})["figures"] = False
    scene = parse_scene(data, str(path))
    out_dir = Path(out_dir or tempfile.mkdtemp(prefix="femdem-damping-"))
    t0 = time.process_time()
    summ = run_specimen_scene(scene, out_dir)
    cpu = time.process_time() - t0
    doc = json.loads((out_dir / "results.json").read_text())
    strain = np.asarray(doc["curve"]["strain"])
    stress = np.asarray(doc["curve"]["stress"])
    ke = np.asarray(doc["curve"]["kinetic_energy"])
    mode = scene.loading.mode

    class _R:  # the fields failure_energetics reads
        pass

    r = _R()
    r.strain, r.stress, r.kinetic = strain, stress, ke
    h = SIZE[mode][1]
    r.dt = summ["dt"]
    r.step = np.rint(np.abs(strain) * h / (scene.loading.velocity * r.dt)).astype(np.int64)
    rho = scene.material.density * scene.loading.stress_scale
    summ.update(
        alpha=float(alpha),
        velocity=scene.loading.velocity,
        scene=str(path),
        cpu_s=cpu,
        branch=post_peak_branch(strain, stress),
        at_peak_strain=stress_at_strain_multiples(strain, stress),
        **failure_energetics(r, mode),
        **first_drop(r, h, rho),
        crack=summ.pop("crack_orientation"),
        run_s=summ["core_seconds"],
        steps=summ["dem_steps"],
    )
    i1 = first_peak(stress)
    summ.update(
        first_peak_stress=float(abs(stress[i1])),
        first_peak_strain=float(abs(strain[i1])),
        specimen={k: summ["specimen"].get(k) for k in ("n", "bonds", "d_min_final", "prepare_s")},
    )
    return summ


def _row(c: dict) -> str:
    b = c["branch"]
    a = c["at_peak_strain"]
    cr = c.get("crack") or {}
    return (
        f"| {c['mode']} | {c['alpha']:g} | {c['velocity'] * 1e3:g} | {c['peak_stress'] / 1e6:.2f} | "
        f"{c['strain_at_peak'] * 1e3:.3f} | {c.get('first_peak_stress', float('nan')) / 1e6:.2f} | "
        f"{b['records']} | {b['strain_span'] * 1e3:.3f} | "
        f"{a['1.5']:.2f} | {a['2']:.2f} | {c.get('dip', float('nan')):.2f} | "
        f"{c.get('drop_transits', float('nan')):.1f} | {c['ke_over_work']:.3f} | "
        f"{cr.get('nx2_broken', float('nan')):.2f} | "
        f"{c['steps']} | {c['cpu_s']:.1f} |"
    )


def markdown_table(study: dict) -> str:
    """Markdown table of :func:`damping_study`'s cases."""
    rows = [
        "| test | alpha | v [mm/s] | peak [MPa] | strain at peak [‰] | first peak [MPa] | records 0.9→0.3 peak | "
        "strain span peak→0.3 [‰] | σ/peak at 1.5 ε_peak | σ/peak at 2 ε_peak | first dip / peak | "
        "0.9→0.6 peak [wave transits] | E_kin/W_platen to failure | <n_x²> broken | steps | CPU [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    rows += [_row(c) for c in study["cases"]]
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m femdem_studies.concrete.damping", description=__doc__.split("\n")[0])
    ap.add_argument("--modes", default="compression", help="comma-separated: compression,tension")
    ap.add_argument("--alphas", default=",".join(f"{a:g}" for a in ALPHAS), help="local damping coefficients")
    ap.add_argument("--velocities", default=",".join(f"{v:g}" for v in VELOCITIES), help="platen velocities [m/s]")
    ap.add_argument("--d-min", type=float, default=4e-3, help="smallest diameter [m] (default 0.004)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scene", type=Path, default=None, help="run this scene (full grading) instead")
    ap.add_argument("--tag", default=None, help="results file tag (default from the options)")
    ap.add_argument("--out", type=Path, default=None, help="results folder (default out/concrete)")
    ap.add_argument("--docs", action="store_true", help="regenerate the documentation: bench/results")
    ap.add_argument("--results-dir", type=Path, default=None, help="results folder (same as --out)")
    a = ap.parse_args(argv)
    try:
        a.results_dir = a.results_dir or output_dirs("concrete", a.out, a.docs).results
    except (ValueError, FileNotFoundError) as exc:
        ap.error(str(exc))
    try:
        alphas = parse_floats(a.alphas, "--alphas")
        vels = parse_floats(a.velocities, "--velocities")
    except ValueError as e:
        ap.error(str(e))
    if any(not 0 <= q < 1 for q in alphas):
        ap.error(f"--alphas: each must be in [0, 1), got {a.alphas!r}")
    if any(not q > 0 for q in vels):
        ap.error(f"--velocities: each must be > 0, got {a.velocities!r}")
    modes = [m.strip() for m in a.modes.split(",")]
    if any(m not in ("compression", "tension") for m in modes):
        ap.error(f"--modes: compression and/or tension, got {a.modes!r}")
    day = _dt.datetime.now(_dt.UTC).date().isoformat()
    a.results_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if a.scene is not None:
        study = {"scene": str(a.scene), "cases": []}
        for v in vels:
            for al in alphas:
                c = scene_case(a.scene, al, v)
                study["cases"].append(c)
                print(_row(c), flush=True)
        tag = a.tag or f"full-{a.scene.stem}"
    else:
        study = damping_study(modes, alphas, vels, a.d_min, a.seed)
        tag = a.tag or f"{a.d_min * 1e3:g}mm-{'-'.join(modes)}"
    study["total_s"] = time.perf_counter() - t0
    study["command"] = "python -m femdem_studies.concrete.damping " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )
    path = a.results_dir / f"concrete-damping-{tag}-{day}.json"
    write_study_json(path, study)
    print(markdown_table(study))
    print(f"results: {path} ({study['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
