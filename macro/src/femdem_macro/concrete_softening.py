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

Regenerate (figure ``docs/figures/concrete-softening.png``, results
``bench/results/concrete-softening-<d_min in mm>mm-<date>.json``; with ``--moments``
``docs/figures/concrete-moments.png`` and ``bench/results/concrete-moments-<d_min>mm-<date>.json``)::

    .venv/bin/python -m femdem_macro.concrete_softening [--d-min 0.004] [--ratios none,1,3,10,30]
    .venv/bin/python -m femdem_macro.concrete_softening --moments none,0.5:0.5,1:1 [--d-min 0.004]

(the softening study is also part of the full ``femdem reproduce concrete``).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import time
from pathlib import Path

import numpy as np

__all__ = ["RATIOS", "MOMENTS", "SIZE", "curve_energetics", "main", "markdown_table", "moments_study",
           "post_peak_branch", "softening_study", "variant_study"]

RATIOS = (None, 1.0, 3.0, 10.0, 30.0)
MOMENTS = (None, (1.0, 0.2), (0.5, 0.5), (1.0, 0.5), (2.0, 0.5), (0.5, 1.0), (1.0, 1.0), (2.0, 1.0))  # (β, η); None: off
SIZE = {"compression": (0.10, 0.10), "tension": (0.06, 0.15)}   # loaded width, height [m]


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
    seg = post[:end + 1] if len(below) else post
    on = (post[:end] <= hi * pk) & (post[:end] >= lo * pk)
    rebound = float(np.max(seg - np.minimum.accumulate(seg)) / pk)
    return {"records": int(on.sum()), "strain_span": float(e[i + min(end, len(post) - 1)] - e[i]),
            "rebound": rebound, "reached_lo": bool(len(below))}


def curve_energetics(res, mode: str) -> dict:
    """Post-peak ``branch`` (:func:`post_peak_branch`), ``platen_work`` = width·height·|∫σ dε| [J/m],
    ``kinetic_max`` [J/m] and ``finite_all`` (stress and kinetic energy finite) of a
    :class:`femdem_rve.specimen.UniaxialResult` of ``mode``'s specimen (:data:`SIZE`)."""
    w, h = SIZE[mode]
    return {"branch": post_peak_branch(res.strain, res.stress),
            "platen_work": float(w * h * abs(np.trapezoid(res.stress, res.strain))),
            "kinetic_max": float(np.max(res.kinetic)) if len(res.kinetic) else 0.0,
            "finite_all": bool(np.all(np.isfinite(res.stress)) and np.all(np.isfinite(res.kinetic)))}


def variant_study(variants, d_min: float = 4e-3, velocity: float = 2.5e-3, seed: int = 1,
                  figure: Path | None = None, title: str = "") -> dict:
    """Compression (square, c = 2.5, t = 1.25 MPa) and tension (dog-bone, c = 1.0, t = 0.5 MPa) for each
    variant ``(label, kwargs)`` (``kwargs`` for :func:`femdem_macro.reproduce_concrete.uniaxial_case`:
    ``softening`` and/or DemParams overrides); each case as ``uniaxial_case`` (run to 0.1 of the peak) plus
    ``label``, ``branch`` (:func:`post_peak_branch`), ``platen_work`` = width·height·∫σ dε [J/m],
    ``kinetic_max`` [J/m], ``broken_total`` and ``damaged_intact`` (bonds softened but not removed at the
    end).  Returns ``{"compression": [...], "tension": [...], "ratio": [f_t / f_c per variant], ...}``;
    writes the figure (curves of both tests) when ``figure`` is given."""
    from .concrete_plots import plot_softening
    from .reproduce_concrete import _strip, uniaxial_case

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
            c["damaged_intact"] = (int(np.sum((res.bond_kappa > 1.0) & res.alive))
                                   if res.bond_kappa is not None else 0)
            curves[mode].append((f"{label}: {c['peak_stress'] / 1e6:.2f} MPa", res.strain, res.stress))
            out[mode].append(_strip(c))
    out["ratio"] = [t["peak_stress"] / c["peak_stress"] for c, t in zip(out["compression"], out["tension"])]
    out["total_s"] = time.perf_counter() - t0
    if figure is not None:
        out["figure"] = str(plot_softening(curves, Path(figure), title))
    return out


def softening_study(d_min: float = 4e-3, velocity: float = 2.5e-3, ratios=RATIOS, seed: int = 1,
                    figure: Path | None = None) -> dict:
    """:func:`variant_study` over bond softening ratios (None = brittle); also ``"ratios"``."""
    variants = [("brittle" if r is None else f"softening r = {r:g}", {"softening": r}) for r in ratios]
    out = variant_study(variants, d_min, velocity, seed, figure,
                        f"bond softening, d_min = {d_min * 1e3:g} mm, v = {velocity * 1e3:g} mm/s")
    out["ratios"] = list(ratios)
    return out


def moments_study(d_min: float = 4e-3, velocity: float = 2.5e-3, moments=MOMENTS, seed: int = 1,
                  figure: Path | None = None, softening: float | None = None) -> dict:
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
            variants.append((f"β = {beta:g}, η = {eta:g}", {**kw, "moments": True, "rolling_beta": float(beta),
                                                            "rolling_eta": float(eta)}))
    soft = "brittle bonds" if softening is None else f"softening r = {softening:g}"
    out = variant_study(variants, d_min, velocity, seed, figure,
                        f"contact moments, {soft}, d_min = {d_min * 1e3:g} mm, v = {velocity * 1e3:g} mm/s")
    out["moments"] = [None if m is None else list(m) for m in moments]
    out["softening"] = softening
    return out


def markdown_table(study: dict) -> str:
    """Markdown table of :func:`softening_study`'s result (for docs/validation.md)."""
    rows = ["| test | variant | peak [MPa] | strain at peak [‰] | records 0.9→0.3 peak | strain span [‰] | "
            "rebound / peak | E_kin,max / W_platen | broken (damaged) bonds | steps | run [s] |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for mode in ("compression", "tension"):
        for c in study[mode]:
            b = c["branch"]
            name = c.get("label") or ("brittle" if c["softening"] is None else f"{c['softening']:g}")
            rows.append(f"| {mode} | {name} | "
                        f"{c['peak_stress'] / 1e6:.2f} | {c['strain_at_peak'] * 1e3:.3f} | {b['records']} | "
                        f"{b['strain_span'] * 1e3:.3f} | {b['rebound']:.3f} | "
                        f"{c['kinetic_max'] / c['platen_work']:.3f} | {c['broken_total']} ({c['damaged_intact']}) | "
                        f"{c['steps']} | {c['run_s']:.1f} |")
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
    ap = argparse.ArgumentParser(prog="python -m femdem_macro.concrete_softening", description=__doc__.split("\n")[0])
    ap.add_argument("--d-min", type=float, default=4e-3, help="smallest diameter [m] (default 0.004)")
    ap.add_argument("--velocity", type=float, default=2.5e-3, help="platen velocity [m/s] (default 0.0025)")
    ap.add_argument("--ratios", type=str, default="none,1,3,10,30", help="softening ratios, 'none' = brittle")
    ap.add_argument("--moments", type=str, default=None,
                    help="contact-moment study instead: comma-separated β:η pairs, 'none' = without moments, "
                    "'default' = MOMENTS")
    ap.add_argument("--softening", type=float, default=None, help="bond softening ratio of the moment study")
    ap.add_argument("--figure", type=Path, default=None,
                    help="figure (default docs/figures/concrete-{softening,moments}[-r<r>][-<d_min>mm][-v<v>mmps].png)")
    ap.add_argument("--seed", type=int, default=1, help="specimen seed (default 1)")
    ap.add_argument("--results-dir", type=Path, default=Path("bench/results"))
    a = ap.parse_args(argv)
    if not a.d_min > 0:
        ap.error(f"--d-min: must be > 0, got {a.d_min}")
    if not a.velocity > 0:
        ap.error(f"--velocity: must be > 0, got {a.velocity}")
    if a.softening is not None and not a.softening > 0:
        ap.error(f"--softening: must be > 0, got {a.softening}")
    kind = "softening" if a.moments is None else "moments"
    suffix = ("" if a.d_min == 4e-3 else f"-{a.d_min * 1e3:g}mm") + ("" if a.velocity == 2.5e-3 else
                                                                    f"-v{a.velocity * 1e3:g}mmps")
    suffix += "" if a.seed == 1 else f"-seed{a.seed}"
    soft = "" if a.moments is None or a.softening is None else f"-r{a.softening:g}"
    figure = a.figure or Path(f"docs/figures/concrete-{kind}{soft}{suffix}.png")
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
    path.write_text(json.dumps(study, indent=1, default=float))
    print(markdown_table(study))
    print(f"results: {path} ({study['total_s']:.0f} s); figure: {study.get('figure')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
