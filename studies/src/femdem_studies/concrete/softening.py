"""Post-peak studies: quasi-static uniaxial compression and tension with brittle and softening bonds, and
with contact moments (rolling resistance).

The bonds of a specimen may soften (``material.contact.softening_ratio`` r, see
:func:`femdem_rve.contact_law.softening_bond`): past its strength a bond's force falls linearly to zero
over r times its elastic limit displacement.  This study runs the reduced specimens of
``femdem reproduce concrete`` (d_min = 4 mm by default) at a quasi-static platen velocity (2.5 mm/s,
converged in rate, see docs/validation.md) for each ratio (None = brittle, the paper's law) and measures
the post-peak branch (:func:`post_peak_branch`), the peak, the strain at peak and the energies.

Contact moments (``physics.contact_moments``, ``material.contact.rolling_stiffness`` β and
``rolling_limit`` η: the periodic cell's rolling law, :func:`femdem_rve.contact_law.rolling_moment`) are
measured the same way by :func:`moments_study` (``--moments β:η,...``; ``none`` = without moments).

Lateral strain control (:func:`lateral_study`, ``--lateral``): the compression test with the top platen
driven by a servo on the specimen's lateral strain (``run_uniaxial(control="lateral")``, the laboratory's
circumferential-strain control of a brittle post-peak) against the velocity-controlled one, same specimen.

Run (figure ``<figures>/concrete-softening.png``, results
``<results>/concrete-softening-<d_min in mm>mm-<date>.json``; with ``--moments``
``<figures>/concrete-moments.png`` and ``<results>/concrete-moments-<d_min>mm-<date>.json``; the folders
are ``out/concrete`` and ``out/concrete/figures``, ``--out DIR``: ``DIR`` and ``DIR/figures``, ``--docs``:
``bench/results`` and ``docs/figures``, see :func:`femdem_studies.paths.output_dirs`)::

    .venv/bin/python -m femdem_studies.concrete.softening [--d-min 0.004] [--ratios none,1,3,10,30] [--docs]
    .venv/bin/python -m femdem_studies.concrete.softening --moments none,0.5:0.5,1:1 [--d-min 0.004]
    .venv/bin/python -m femdem_studies.concrete.softening --lateral --ratios none,10 [--d-min 0.004]

(``--lateral``: figure ``<figures>/concrete-lateral-control.png``, results
``<results>/concrete-lateral-<d_min>mm-<date>.json``)

(the softening study is also part of the full ``femdem reproduce concrete``).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import time
from pathlib import Path

import numpy as np

from femdem_macro.run_record import write_study_json
from femdem_rve.params import DemParams
from femdem_rve.specimen import run_uniaxial

from ..paths import output_dirs
from .cases import BASE, COMP, GAMMA, SIZE, STRESS_SCALE, after_peak, prepared_specimen, public_fields, uniaxial_case
from .plots import plot_softening, pyplot, save_figure

__all__ = [
    "RATIOS",
    "MOMENTS",
    "SIZE",
    "LATERAL",
    "curve_energetics",
    "lateral_case",
    "lateral_study",
    "lateral_table",
    "main",
    "markdown_table",
    "moments_study",
    "post_peak_branch",
    "softening_study",
    "variant_study",
]

RATIOS = (None, 1.0, 3.0, 10.0, 30.0)
MOMENTS = (
    None,
    (1.0, 0.2),
    (0.5, 0.5),
    (1.0, 0.5),
    (2.0, 0.5),
    (0.5, 1.0),
    (1.0, 1.0),
    (2.0, 1.0),
)  # (β, η); None: off
# servo of the lateral-control runs: target lateral strain rate [1/s] (platen about 1.1 mm/s before the
# peak at d_min = 4 mm), error at which the forward speed saturates [-], forward / backward speed limits
# [m/s], steps between servo updates, final target lateral strain [-]
LATERAL = dict(
    lateral_rate=5e-3, lateral_tolerance=1e-4, velocity=2.5e-3, retract_velocity=0.25, servo_every=20, final_strain=5e-3
)


def post_peak_branch(strain: np.ndarray, stress: np.ndarray, hi: float = 0.9, lo: float = 0.3) -> dict:
    """The descending branch after the peak of ``|stress|`` until it first falls below ``lo`` times the
    peak: ``records`` on it between ``lo`` and ``hi`` times the peak [-], ``strain_span`` the strain from
    the peak to its end [-] (magnitudes), ``rebound`` the largest rise of ``|stress|`` above its running
    minimum on the branch, as a fraction of the peak [-] (0 for a monotonic branch)."""
    s = np.abs(np.asarray(stress, float))
    e = np.abs(np.asarray(strain, float))
    if len(s) == 0:
        return {"records": 0, "strain_span": 0.0, "rebound": 0.0, "reached_lo": False}
    i = int(np.argmax(s))
    pk = s[i]
    post = s[i:]
    below = np.nonzero(post < lo * pk)[0]
    end = int(below[0]) if len(below) else len(post)
    seg = post[: end + 1] if len(below) else post
    on = (post[:end] <= hi * pk) & (post[:end] >= lo * pk)
    rebound = float(np.max(seg - np.minimum.accumulate(seg)) / pk)
    return {
        "records": int(on.sum()),
        "strain_span": float(e[i + min(end, len(post) - 1)] - e[i]),
        "rebound": rebound,
        "reached_lo": bool(len(below)),
    }


def curve_energetics(res, mode: str) -> dict:
    """Post-peak ``branch`` (:func:`post_peak_branch`), ``platen_work`` = width·height·|∫σ dε| [J/m],
    ``kinetic_max`` [J/m] and ``finite_all`` (stress and kinetic energy finite) of a
    :class:`femdem_rve.specimen.UniaxialResult` of ``mode``'s specimen (:data:`SIZE`)."""
    w, h = SIZE[mode]
    return {
        "branch": post_peak_branch(res.strain, res.stress),
        "platen_work": float(w * h * abs(np.trapezoid(res.stress, res.strain))),
        "kinetic_max": float(np.max(res.kinetic)) if len(res.kinetic) else 0.0,
        "finite_all": bool(np.all(np.isfinite(res.stress)) and np.all(np.isfinite(res.kinetic))),
    }


def variant_study(
    variants, d_min: float = 4e-3, velocity: float = 2.5e-3, seed: int = 1, figure: Path | None = None, title: str = ""
) -> dict:
    """Compression (square, c = 2.5, t = 1.25 MPa) and tension (dog-bone, c = 1.0, t = 0.5 MPa) for each
    variant ``(label, kwargs)`` (``kwargs`` for :func:`femdem_studies.concrete.cases.uniaxial_case`:
    ``softening`` and/or DemParams overrides); each case as ``uniaxial_case`` (run to 0.1 of the peak) plus
    ``label``, ``branch`` (:func:`post_peak_branch`), ``platen_work`` = width·height·∫σ dε [J/m],
    ``kinetic_max`` [J/m], ``broken_total`` and ``damaged_intact`` (bonds softened but not removed at the
    end).  Returns ``{"compression": [...], "tension": [...], "ratio": [f_t / f_c per variant], ...}``;
    writes the figure (curves of both tests) when ``figure`` is given."""
    t0 = time.perf_counter()
    out: dict = {"d_min": d_min, "velocity": velocity, "seed": seed, "labels": [lab for lab, _ in variants]}
    curves: dict = {}
    for mode in ("compression", "tension"):
        out[mode] = []
        curves[mode] = []
        for label, kw in variants:
            c = uniaxial_case(mode, d_min, velocity=velocity, seed=seed, keep=True, stop_fraction=0.1, **kw)
            res = c["_res"]
            c.update(curve_energetics(res, mode))
            c["label"] = label
            c["broken_total"] = int(np.sum(~res.alive))
            c["damaged_intact"] = int(np.sum((res.bond_kappa > 1.0) & res.alive)) if res.bond_kappa is not None else 0
            curves[mode].append((f"{label}: {c['peak_stress'] / 1e6:.2f} MPa", res.strain, res.stress))
            out[mode].append(public_fields(c))
    out["ratio"] = [t["peak_stress"] / c["peak_stress"] for c, t in zip(out["compression"], out["tension"])]
    out["total_s"] = time.perf_counter() - t0
    if figure is not None:
        out["figure"] = str(plot_softening(curves, Path(figure), title))
    return out


def softening_study(
    d_min: float = 4e-3, velocity: float = 2.5e-3, ratios=RATIOS, seed: int = 1, figure: Path | None = None
) -> dict:
    """:func:`variant_study` over bond softening ratios (None = brittle); also ``"ratios"``."""
    variants = [("brittle" if r is None else f"softening r = {r:g}", {"softening": r}) for r in ratios]
    out = variant_study(
        variants,
        d_min,
        velocity,
        seed,
        figure,
        f"bond softening, d_min = {d_min * 1e3:g} mm, v = {velocity * 1e3:g} mm/s",
    )
    out["ratios"] = list(ratios)
    return out


def moments_study(
    d_min: float = 4e-3,
    velocity: float = 2.5e-3,
    moments=MOMENTS,
    seed: int = 1,
    figure: Path | None = None,
    softening: float | None = None,
) -> dict:
    """:func:`variant_study` over contact moments ``(β, η)`` (``rolling_beta``: k_r = β k_s R_eff², and
    ``rolling_eta``: |M| <= η R_eff F_n; None = without moments), brittle bonds or ``softening``; also
    ``"moments"``."""
    variants = []
    for m in moments:
        kw: dict = {"softening": softening}
        if m is None:
            variants.append(("no moments", kw))
        else:
            beta, eta = m
            variants.append(
                (
                    f"β = {beta:g}, η = {eta:g}",
                    {**kw, "moments": True, "rolling_beta": float(beta), "rolling_eta": float(eta)},
                )
            )
    soft = "brittle bonds" if softening is None else f"softening r = {softening:g}"
    out = variant_study(
        variants,
        d_min,
        velocity,
        seed,
        figure,
        f"contact moments, {soft}, d_min = {d_min * 1e3:g} mm, v = {velocity * 1e3:g} mm/s",
    )
    out["moments"] = [None if m is None else list(m) for m in moments]
    out["softening"] = softening
    return out


def lateral_case(
    d_min: float = 4e-3, softening: float | None = None, seed: int = 1, n_records: int = 4000, **servo
) -> dict:
    """Compression of ``femdem reproduce concrete``'s square specimen under lateral strain control
    (:data:`LATERAL`, overridden by ``servo``; brittle bonds or ``softening``), run to 0.1 of the peak.
    Returns the peak [Pa], strain at peak [-], :func:`curve_energetics`, ``snap_back`` = (axial strain at
    the peak - the smallest one after it) [-], ``tracking`` = the largest |lateral strain - target| before
    the peak [-], ``lateral_at_peak`` [-], ``steps``, ``run_s`` [s] (wall) and, under ``"_res"``, the result."""

    kw = {**LATERAL, **servo}
    spec = prepared_specimen(True, d_min, 16e-3, GAMMA, seed)
    t0 = time.perf_counter()
    res = run_uniaxial(
        spec,
        DemParams(**BASE, **COMP),
        mode="compression",
        clamp_depth=0.015,
        stop_fraction=0.1,
        stress_scale=STRESS_SCALE,
        softening=softening,
        control="lateral",
        n_records=n_records,
        **kw,
    )
    run_s = time.perf_counter() - t0
    i = int(np.argmax(res.stress))
    target = kw["lateral_rate"] * res.step * res.dt
    out = {
        "d_min": d_min,
        "softening": softening,
        "servo": kw,
        "peak_stress": float(res.stress[i]),
        "strain_at_peak": float(res.strain[i]),
        "lateral_at_peak": float(res.lateral_strain[i]),
        "snap_back": float(res.strain[i] - np.min(res.strain[i:])),
        "tracking": float(np.max(np.abs(res.lateral_strain[: i + 1] - target[: i + 1]))),
        "steps": res.steps,
        "run_s": run_s,
        **curve_energetics(res, "compression"),
    }
    out["_res"] = res
    return out


def lateral_study(d_min: float = 4e-3, ratios=(None,), seed: int = 1, figure: Path | None = None, **servo) -> dict:
    """For each bond law in ``ratios`` (None = brittle): the velocity-controlled compression at
    ``LATERAL["velocity"]`` (:func:`femdem_studies.concrete.cases.uniaxial_case`, 0.1 of the peak) and the
    lateral-controlled one (:func:`lateral_case`); ``{"cases": [{"softening", "velocity": {...}, "lateral":
    {...}}], ...}``; the figure (stress against axial and against lateral strain) when ``figure`` is given."""
    t0 = time.perf_counter()
    out: dict = {"d_min": d_min, "seed": seed, "servo": {**LATERAL, **servo}, "cases": []}
    curves = []
    for r in ratios:
        vel = uniaxial_case(
            "compression",
            d_min,
            velocity=out["servo"]["velocity"],
            seed=seed,
            keep=True,
            stop_fraction=0.1,
            softening=r,
        )
        vel.update(curve_energetics(vel["_res"], "compression"))
        lat = lateral_case(d_min, r, seed, **servo)
        for q in (vel, lat):
            q.update(after_peak(q["_res"]))
        name = "brittle" if r is None else f"r = {r:g}"
        curves.append((name, vel["_res"], lat["_res"]))
        out["cases"].append({"softening": r, "velocity": public_fields(vel), "lateral": public_fields(lat)})
    out["total_s"] = time.perf_counter() - t0
    if figure is not None:
        out["figure"] = str(_plot_lateral(curves, Path(figure), f"lateral strain control, d_min = {d_min * 1e3:g} mm"))
    return out


def _plot_lateral(curves, path: Path, title: str) -> Path:
    """Stress against axial strain (left) and against the lateral strain of the lateral runs (right)."""
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for k, (name, rv, rl) in enumerate(curves):
        col = f"C{k}"
        a.plot(rv.strain * 1e3, rv.stress / 1e6, color=col, ls=":", lw=1.0, label=f"{name}, platen velocity")
        a.plot(rl.strain * 1e3, rl.stress / 1e6, color=col, lw=1.2, label=f"{name}, lateral control")
        b.plot(rl.lateral_strain * 1e3, rl.stress / 1e6, color=col, lw=1.2, label=f"{name}, lateral control")
    a.set_xlabel("axial strain (platen) [‰]")
    b.set_xlabel("lateral strain (edge bands) [‰]")
    b.set_xlim(0, min(6.0, b.get_xlim()[1]))
    for ax in (a, b):
        ax.set_ylabel("compressive stress [MPa]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, path, title)


def lateral_table(study: dict) -> str:
    """Markdown table of :func:`lateral_study`'s result (for docs/validation.md)."""
    rows = [
        "| bonds | control | peak [MPa] | strain at peak [‰] | records 0.9→0.3 peak | rebound / peak | "
        "snap-back [‰] | steps peak→0.3 peak | min σ after peak / peak | E_kin,max / W_platen | steps | run [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in study["cases"]:
        name = "brittle" if c["softening"] is None else f"r = {c['softening']:g}"
        for ctl in ("velocity", "lateral"):
            q = c[ctl]
            sb = f"{q['snap_back'] * 1e3:.3f}" if "snap_back" in q else "–"
            rows.append(
                f"| {name} | {ctl} | {q['peak_stress'] / 1e6:.2f} | {q['strain_at_peak'] * 1e3:.3f} | "
                f"{q['branch']['records']} | {q['branch']['rebound']:.3f} | {sb} | "
                f"{q['branch_steps']}{'' if q['branch']['reached_lo'] else ' (not reached)'} | "
                f"{q['min_after_peak']:.3f} | "
                f"{q['kinetic_max'] / q['platen_work']:.3f} | {q['steps']} | {q['run_s']:.1f} |"
            )
    return "\n".join(rows)


def markdown_table(study: dict) -> str:
    """Markdown table of :func:`softening_study`'s result (for docs/validation.md)."""
    rows = [
        "| test | variant | peak [MPa] | strain at peak [‰] | records 0.9→0.3 peak | strain span [‰] | "
        "rebound / peak | E_kin,max / W_platen | broken (damaged) bonds | steps | run [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for mode in ("compression", "tension"):
        for c in study[mode]:
            b = c["branch"]
            name = c.get("label") or ("brittle" if c["softening"] is None else f"{c['softening']:g}")
            rows.append(
                f"| {mode} | {name} | "
                f"{c['peak_stress'] / 1e6:.2f} | {c['strain_at_peak'] * 1e3:.3f} | {b['records']} | "
                f"{b['strain_span'] * 1e3:.3f} | {b['rebound']:.3f} | "
                f"{c['kinetic_max'] / c['platen_work']:.3f} | {c['broken_total']} ({c['damaged_intact']}) | "
                f"{c['steps']} | {c['run_s']:.1f} |"
            )
    names = study.get("labels") or ["brittle" if r is None else f"r = {r:g}" for r in study["ratios"]]
    rows += ["", "f_t/f_c: " + ", ".join(f"{n} {q:.3f}" for n, q in zip(names, study["ratio"]))]
    return "\n".join(rows)


def _parse_moments(text: str) -> list:
    """``"none,0.5:0.5,1:1"`` -> ``[None, (0.5, 0.5), (1.0, 1.0)]`` ((β, η) pairs, ``none`` = off)."""
    out: list = []
    for q in text.split(","):
        q = q.strip().lower()
        if q == "none":
            out.append(None)
            continue
        beta, eta = (float(v) for v in q.split(":"))
        if not (beta >= 0 and eta >= 0):
            raise ValueError(q)
        out.append((beta, eta))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m femdem_studies.concrete.softening", description=__doc__.split("\n")[0])
    ap.add_argument("--d-min", type=float, default=4e-3, help="smallest diameter [m] (default 0.004)")
    ap.add_argument("--velocity", type=float, default=2.5e-3, help="platen velocity [m/s] (default 0.0025)")
    ap.add_argument("--ratios", type=str, default="none,1,3,10,30", help="softening ratios, 'none' = brittle")
    ap.add_argument(
        "--moments",
        type=str,
        default=None,
        help="contact-moment study instead: comma-separated β:η pairs, 'none' = without moments, 'default' = MOMENTS",
    )
    ap.add_argument("--softening", type=float, default=None, help="bond softening ratio of the moment study")
    ap.add_argument(
        "--lateral",
        action="store_true",
        help="lateral strain control study instead (compression, the bond laws of --ratios, default brittle)",
    )
    ap.add_argument(
        "--figure",
        type=Path,
        default=None,
        help="figure (default <figures>/concrete-{softening,moments}[-r<r>][-<d_min>mm][-v<v>mmps].png)",
    )
    ap.add_argument("--seed", type=int, default=1, help="specimen seed (default 1)")
    ap.add_argument("--out", type=Path, default=None, help="folder of the results and figures/ (default out/concrete)")
    ap.add_argument("--docs", action="store_true", help="regenerate the documentation: bench/results and docs/figures")
    ap.add_argument("--results-dir", type=Path, default=None, help="results folder (default: from --out / --docs)")
    a = ap.parse_args(argv)
    try:
        dirs = output_dirs("concrete", a.out, a.docs)
    except (ValueError, FileNotFoundError) as exc:
        ap.error(str(exc))
    a.results_dir = a.results_dir or dirs.results
    if not a.d_min > 0:
        ap.error(f"--d-min: must be > 0, got {a.d_min}")
    if not a.velocity > 0:
        ap.error(f"--velocity: must be > 0, got {a.velocity}")
    if a.softening is not None and not a.softening > 0:
        ap.error(f"--softening: must be > 0, got {a.softening}")
    if a.lateral:
        try:
            ratios = [
                None if q.strip().lower() == "none" else float(q)
                for q in ("none" if a.ratios == ap.get_default("ratios") else a.ratios).split(",")
            ]
        except ValueError:
            ap.error(f"--ratios: comma-separated numbers or 'none', got {a.ratios!r}")
        sfx = ("" if a.d_min == 4e-3 else f"-{a.d_min * 1e3:g}mm") + ("" if a.seed == 1 else f"-seed{a.seed}")
        study = lateral_study(a.d_min, ratios, a.seed, a.figure or dirs.figures / f"concrete-lateral-control{sfx}.png")
        a.results_dir.mkdir(parents=True, exist_ok=True)
        day = _dt.datetime.now(_dt.UTC).date().isoformat()
        path = (
            a.results_dir / f"concrete-lateral-{a.d_min * 1e3:g}mm{'' if a.seed == 1 else f'-seed{a.seed}'}-{day}.json"
        )
        write_study_json(path, study)
        print(lateral_table(study))
        print(f"results: {path} ({study['total_s']:.0f} s); figure: {study.get('figure')}")
        return 0
    kind = "softening" if a.moments is None else "moments"
    suffix = ("" if a.d_min == 4e-3 else f"-{a.d_min * 1e3:g}mm") + (
        "" if a.velocity == 2.5e-3 else f"-v{a.velocity * 1e3:g}mmps"
    )
    suffix += "" if a.seed == 1 else f"-seed{a.seed}"
    soft = "" if a.moments is None or a.softening is None else f"-r{a.softening:g}"
    figure = a.figure or dirs.figures / f"concrete-{kind}{soft}{suffix}.png"
    if a.moments is None:
        try:
            ratios = [None if q.strip().lower() == "none" else float(q) for q in a.ratios.split(",")]
        except ValueError:
            ap.error(f"--ratios: comma-separated numbers or 'none', got {a.ratios!r}")
        study = softening_study(a.d_min, a.velocity, ratios, seed=a.seed, figure=figure)
    else:
        try:
            moments = list(MOMENTS) if a.moments.strip() == "default" else _parse_moments(a.moments)
        except ValueError:
            ap.error(f"--moments: comma-separated beta:eta pairs (>= 0) or 'none', got {a.moments!r}")
        study = moments_study(a.d_min, a.velocity, moments, seed=a.seed, figure=figure, softening=a.softening)
    a.results_dir.mkdir(parents=True, exist_ok=True)
    day = _dt.datetime.now(_dt.UTC).date().isoformat()
    vel = ("" if a.velocity == 2.5e-3 else f"-v{a.velocity * 1e3:g}mmps") + ("" if a.seed == 1 else f"-seed{a.seed}")
    path = a.results_dir / f"concrete-{kind}{soft}-{a.d_min * 1e3:g}mm{vel}-{day}.json"
    write_study_json(path, study)
    print(markdown_table(study))
    print(f"results: {path} ({study['total_s']:.0f} s); figure: {study.get('figure')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
