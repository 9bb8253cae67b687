"""``femdem reproduce concrete``: the paper's §4 studies on bounded DEM specimens.

Studies (each a list of uniaxial runs, results to ``<results_dir>/concrete-<date>[-quick].json`` and
figures to ``<figures_dir>/concrete-*.png``: under ``out/`` unless the caller says otherwise;
``femdem reproduce concrete --docs`` regenerates ``bench/results`` and ``docs/figures``):

* baseline: compression of the 10 x 10 cm square (c = 2.5, t = 1.25 MPa) and tension of the
  dog-bone (c = 1.0, t = 0.5 MPa), plus tension with the compression parameters (strength ratio);
  dense packing, bonds on its contacts (gamma = 1.05), stresses x STRESS_SCALE (the calibration);
* grading (Fig. 6): d_min = 2, 1, 0.5 mm, d_max = 16 mm, compression and tension;
* velocity (Fig. 7): platen velocity 250 mm/s down to 0.0025 mm/s (the paper's 0.0025-25 mm/s and one
  decade above), compression and tension, dynamic mode, on a reduced grading (d_min = 4 mm) because
  the step count grows as 1 / velocity, with the inertial number of each run;
* seed ensemble: every grading over seeds 1-8 at 25 mm/s (:mod:`femdem_studies.concrete.ensemble`); the
  issue's criteria (strength, f_t/f_c) are judged on its means;
* interaction factor (full run only): gamma = 1 ... 1.8 on the dense packing, unscaled stresses;
* sensitivity: each contact parameter changed alone, compression peak (d_min = 2 mm);
* bond softening (full run only): quasi-static (2.5 mm/s) compression and tension, brittle bonds and
  softening ratios :data:`femdem_studies.concrete.softening.RATIOS` (d_min = 4 mm), post-peak branch;
* contact moments (full run only): the same with rolling resistance (β, η) in
  :data:`femdem_studies.concrete.softening.MOMENTS` (d_min = 4 mm).

``quick=True`` shrinks every study (d_min >= 2 mm, fewer velocities) to run in about a minute.
"""

from __future__ import annotations

import datetime as _dt
import time
from pathlib import Path

from femdem_macro.run_record import write_study_json

from ..concrete.cases import BASE, COMP, GAMMA, STRESS_SCALE, public_fields, uniaxial_case
from ..concrete.ensemble import ensemble_table, seed_ensemble
from ..concrete.plots import plot_curves, plot_fracture, plot_strength_velocity
from ..concrete.softening import MOMENTS, RATIOS, markdown_table, moments_study, softening_study

__all__ = ["reproduce_concrete", "headline", "case_count", "markdown_tables"]

# platen velocities [m/s]: the paper's range 0.0025-25 mm/s and one decade above. The step count grows
# as 1 / v: the slowest compression run alone is about 160 M DEM steps (half an hour on a free core,
# d_min = 4 mm); the quick version stops at 25 mm/s
_SWEEP = [0.25, 0.025, 0.0025, 0.00025, 2.5e-5, 2.5e-6]
VELOCITIES = {"compression": _SWEEP, "tension": _SWEEP}
VELOCITIES_QUICK = {"compression": [0.25, 0.025], "tension": [0.25, 0.025]}
GAMMAS = [1.0, 1.05, 1.2, 1.5, 1.8]
ENSEMBLE_SEEDS = tuple(range(1, 9))  # seed ensemble of the full run, every grading of the study
ENSEMBLE_SEEDS_QUICK = (1, 2, 3)
ENSEMBLE_D_MIN_QUICK = (4e-3,)


def case_count(quick: bool) -> int:
    """Uniaxial runs of :func:`reproduce_concrete`: baseline 3, grading 2·len(d_min), velocity
    len(v_compression) + len(v_tension), sensitivity 1 + 8, seed ensemble 3·len(seeds)·len(d_min) (3·3·1
    quick, 3·8·3 full), and (full run only)
    the interaction-factor study 3·len(GAMMAS), the softening study 2·len(RATIOS) and the contact-moment
    study 2·len(MOMENTS) (the progress bar's total)."""
    vel = VELOCITIES_QUICK if quick else VELOCITIES
    n_ens = 3 * (len(ENSEMBLE_SEEDS_QUICK) * len(ENSEMBLE_D_MIN_QUICK) if quick else len(ENSEMBLE_SEEDS) * 3)
    return (
        3
        + 2 * (2 if quick else 3)
        + len(vel["compression"])
        + len(vel["tension"])
        + 9
        + n_ens
        + (0 if quick else 3 * len(GAMMAS) + 2 * len(RATIOS) + 2 * len(MOMENTS))
    )


def reproduce_concrete(
    quick: bool = False,
    out_dir: Path | str | None = None,
    figures_dir: Path | None = None,
    results_dir: Path | None = None,
) -> dict:
    """Run the studies (relative paths from the working directory).

    Writes ``results_dir/concrete-<date>[-quick].json`` (default ``out_dir``) and the figures to
    ``figures_dir`` (default ``out_dir/figures``); ``out_dir`` defaults to
    ``out/reproduce-concrete[-quick]``.  Returns the study with ``results`` (JSON path), ``figures``
    (paths) and ``ok``.
    """
    out_dir = Path(out_dir or Path("out") / ("reproduce-concrete" + ("-quick" if quick else "")))
    figs = Path(figures_dir or out_dir / "figures")
    t0 = time.perf_counter()
    dmin_base = 2e-3 if quick else 0.5e-3
    doc: dict = {
        "format": "femdem-concrete/1",
        "quick": quick,
        "gamma": GAMMA,
        "stress_scale": STRESS_SCALE,
        "packing": "dense",
        "base_params": BASE,
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
    comp = uniaxial_case("compression", dmin_base, keep=True)
    tens = uniaxial_case("tension", dmin_base, keep=True)
    tens_same = uniaxial_case("tension", dmin_base, **COMP)
    doc["baseline"] = {
        "compression": public_fields(comp),
        "tension": public_fields(tens),
        "tension_comp_params": public_fields(tens_same),
        "ratio_tension_params": tens["peak_stress"] / comp["peak_stress"],
        "ratio_same_params": tens_same["peak_stress"] / comp["peak_stress"],
    }
    for case, name in ((comp, "compression"), (tens, "tension")):
        s = case["_spec"]
        plot_fracture(
            s.x,
            s.radius,
            s.bonds,
            case["_at_fail"],
            s.poly,
            figs / f"concrete-fracture-{name}.png",
            f"{name}: broken bonds at failure, <n_x²> = {case['crack']['nx2_broken']:.2f}",
        )
    plot_curves(
        [("compression", comp["_res"].strain, comp["_res"].stress)],
        figs / "concrete-compression.png",
        f"uniaxial compression, peak {comp['peak_stress'] / 1e6:.1f} MPa",
    )
    plot_curves(
        [("tension (c=1.0, t=0.5 MPa)", tens["_res"].strain, tens["_res"].stress)],
        figs / "concrete-tension.png",
        f"uniaxial tension, peak {tens['peak_stress'] / 1e6:.2f} MPa",
        tension=True,
    )
    # grading (Fig. 6)
    dmins = [4e-3, 2e-3] if quick else [2e-3, 1e-3, 0.5e-3]
    grading = {"compression": [], "tension": []}
    for mode in ("compression", "tension"):
        curves = []
        for dm in dmins:
            c = uniaxial_case(mode, dm, keep=True)
            curves.append(
                (f"d_min={dm * 1e3:g} mm, d50={c['d50_mass'] * 1e3:.1f} mm", c["_res"].strain, c["_res"].stress)
            )
            grading[mode].append(public_fields(c))
        plot_curves(curves, figs / f"concrete-grading-{mode}.png", f"grading, {mode}", tension=mode == "tension")
    doc["grading"] = grading
    # velocity (Fig. 7), reduced grading
    vels_by_mode = VELOCITIES_QUICK if quick else VELOCITIES
    dm_v = 4e-3  # the step count grows as 1 / v: the coarse grading makes 0.25 (0.025) mm/s affordable
    velocity = {"compression": [], "tension": [], "d_min": dm_v}
    for mode in ("compression", "tension"):
        curves = []
        for v in vels_by_mode[mode]:
            c = uniaxial_case(mode, dm_v, velocity=v, keep=True)
            curves.append((f"v = {v * 1e3:g} mm/s", c["_res"].strain, c["_res"].stress))
            velocity[mode].append(public_fields(c))
        plot_curves(
            curves, figs / f"concrete-velocity-{mode}.png", f"loading velocity, {mode}", tension=mode == "tension"
        )
    doc["velocity"] = velocity
    plot_strength_velocity(
        {m: [(c["velocity"], c["peak_stress"]) for c in velocity[m]] for m in ("compression", "tension")},
        figs / "concrete-strength-velocity.png",
    )
    # sensitivity of the compression peak
    dm_s = 4e-3 if quick else 2e-3
    ref = uniaxial_case("compression", dm_s)
    changes = [
        ("E", 190e9),
        ("E", 760e9),
        ("ks_kn", 0.1),
        ("ks_kn", 0.4),
        ("cohesion_Pa", 5.0e6),
        ("tensile_Pa", 2.5e6),
        ("friction_deg", 15.0),
        ("friction_deg", 45.0),
    ]
    sens = {"d_min": dm_s, "reference": public_fields(ref), "rows": []}
    for name, val in changes:
        c = uniaxial_case("compression", dm_s, **{name: val})
        sens["rows"].append(
            {
                "param": name,
                "value": val,
                "peak_stress": c["peak_stress"],
                "strain_at_peak": c["strain_at_peak"],
                "peak_ratio": c["peak_stress"] / ref["peak_stress"],
                "run_s": c["run_s"],
            }
        )
    doc["sensitivity"] = sens
    # seed ensemble (the trends above are single-seed, one realization each): every grading (4 mm quick)
    # over seeds 1-8 (1-3 quick) at the baseline velocity; the criteria are judged on its means
    doc["scatter"] = seed_ensemble(
        ENSEMBLE_D_MIN_QUICK if quick else dmins, ENSEMBLE_SEEDS_QUICK if quick else ENSEMBLE_SEEDS
    )
    # interaction factor on the dense packing, unscaled stresses (full run only): what gamma would
    # have to be to reach the paper's strength with its bond values, and what it does to the ratio
    if not quick:
        rows = []
        for g in GAMMAS:
            c = uniaxial_case("compression", 2e-3, gamma=g, stress_scale=1.0)
            t = uniaxial_case("tension", 2e-3, gamma=g, stress_scale=1.0)
            ts = uniaxial_case("tension", 2e-3, gamma=g, stress_scale=1.0, **COMP)
            rows.append(
                {
                    "gamma": g,
                    "bond_coordination_compression": 2 * c["bonds"] / c["n"],
                    "compression": c["peak_stress"],
                    "strain_at_peak": c["strain_at_peak"],
                    "tension": t["peak_stress"],
                    "tension_comp_params": ts["peak_stress"],
                    "ratio_tension_params": t["peak_stress"] / c["peak_stress"],
                    "ratio_same_params": ts["peak_stress"] / c["peak_stress"],
                    "nx2_compression": c["crack"]["nx2_broken"],
                    "nx2_tension": t["crack"]["nx2_broken"],
                }
            )
        doc["gamma_study"] = {"d_min": 2e-3, "stress_scale": 1.0, "rows": rows}
        doc["softening"] = softening_study(figure=figs / "concrete-softening.png")
        doc["moments"] = moments_study(figure=figs / "concrete-moments.png")
    doc["total_s"] = time.perf_counter() - t0
    res_dir = Path(results_dir or out_dir)
    res_dir.mkdir(parents=True, exist_ok=True)
    path = res_dir / f"concrete-{_dt.datetime.now(_dt.UTC).date().isoformat()}{'-quick' if quick else ''}.json"
    write_study_json(path, doc)
    b = doc["baseline"]
    doc.update(
        path=str(path),
        results=str(path),
        figures=sorted(str(p) for p in figs.glob("concrete-*.png")),
        ok=bool(
            b["compression"]["finite"]
            and b["tension"]["finite"]
            and all(row[k]["finite"] for row in doc["scatter"]["rows"] for k in ("compression", "tension"))
        ),
    )
    return doc


def headline(doc: dict) -> str:
    """The study's headline numbers (printed by ``femdem reproduce concrete``): the baseline peaks and the
    seed ensemble's compressive strength and f_t/f_c at its finest grading."""
    b = doc["baseline"]
    ens = doc["scatter"]
    r = min(ens["rows"], key=lambda row: row["d_min"])
    rt = r["ratio_tension_params"]
    return (
        f"baseline (seed 1): compression peak {b['compression']['peak_stress'] / 1e6:.2f} MPa at "
        f"{b['compression']['strain_at_peak'] * 1e3:.2f} permil, "
        f"tension peak {b['tension']['peak_stress'] / 1e6:.3f} MPa\n"
        f"seed ensemble (d_min = {r['d_min'] * 1e3:g} mm, {len(ens['seeds'])} seeds): compression peak "
        f"{r['compression']['peak']['mean'] / 1e6:.2f} ± {r['compression']['peak']['std'] / 1e6:.2f} MPa, "
        f"f_t/f_c (paper's sets) {rt['value']:.3f} ± {rt['sem']:.3f} (1/{1 / rt['value']:.1f})"
    )


def _row(c: dict) -> str:
    return (
        f"| {c['peak_stress'] / 1e6:.2f} | {c['strain_at_peak'] * 1e3:.3f} | {c['crack']['nx2_broken']:.2f} "
        f"({c['crack']['nx2_all']:.2f}) | {c['n']} | {c['steps']} | {c['run_s']:.1f} |"
    )


#: The columns of :func:`_row` (markdown header and separator)
_ROW_HEAD = "| peak [MPa] | strain at peak [‰] | ⟨n_x²⟩ broken (all) | discs | steps | run [s] |"
_ROW_SEP = "|---|---|---|---|---|---|"


def _baseline_table(doc: dict) -> list[str]:
    """The baseline tests (compression, the two tensions) and their strength ratios."""
    b = doc["baseline"]
    lam = doc.get("stress_scale", 1.0)
    sp = b["compression"].get("specimen") or {}
    out = [
        f"**Baseline** (d = 0.5–16 mm unless quick, 25 mm/s; {doc.get('packing', 'rsa')} packing, "
        f"γ = {doc['gamma']:g}, stress scale {lam:g}"
        + (
            f"; compression specimen: disc area {sp['area_fraction_final']:.3f}, bond coordination "
            f"{sp['bond_coordination']:.2f}, final d {sp['d_min_final'] * 1e3:.2f}–{sp['d_max_final'] * 1e3:.1f} mm, "
            f"prepared in {sp['prepare_s']:.0f} s"
            if sp.get("d_min_final")
            else ""
        )
        + ")",
        "",
        "| test " + _ROW_HEAD,
        "|---" + _ROW_SEP,
    ]
    for name, key in (
        ("compression c=2.5, t=1.25 MPa", "compression"),
        ("tension c=1.0, t=0.5 MPa", "tension"),
        ("tension c=2.5, t=1.25 MPa", "tension_comp_params"),
    ):
        out.append(f"| {name} " + _row(b[key]))
    out += [
        "",
        f"f_t/f_c: {b['ratio_same_params']:.3f} (same bond parameters), "
        f"{b['ratio_tension_params']:.3f} (the paper's two parameter sets)",
        "",
    ]
    return out


def _grading_table(doc: dict) -> list[str]:
    """The grading sweep (d_min at d_max = 16 mm)."""
    out = [
        "**Grading** (d_max = 16 mm, 25 mm/s)",
        "",
        "| test | d_min [mm] | d50 by mass [mm] | d50 by number [mm] " + _ROW_HEAD,
        "|---|---|---|---" + _ROW_SEP,
    ]
    for mode in ("compression", "tension"):
        for c in doc["grading"][mode]:
            out.append(
                f"| {mode} | {c['d_min'] * 1e3:g} | {c['d50_mass'] * 1e3:.2f} | {c['d50_number'] * 1e3:.2f} " + _row(c)
            )
    return out


def _velocity_table(doc: dict) -> list[str]:
    """The loading velocity sweep with inertial numbers and wave transits."""
    out = [
        "",
        f"**Velocity** (d_min = {doc['velocity']['d_min'] * 1e3:g} mm, dynamic mode; I = inertial "
        "number (v/H)·d50·√(ρ/peak), transits = strain at peak·√(E_sec/ρ)/v: elastic-wave transits of the "
        "height before the peak)",
        "",
        "| test | v [mm/s] | I | transits " + _ROW_HEAD,
        "|---|---|---|---" + _ROW_SEP,
    ]
    for mode in ("compression", "tension"):
        for c in doc["velocity"][mode]:
            out.append(
                f"| {mode} | {c['velocity'] * 1e3:g} | {c.get('inertial_number', float('nan')):.1e} | "
                f"{c.get('transits_to_peak', float('nan')):.0f} " + _row(c)
            )
    return out


def _sensitivity_table(sens: dict) -> list[str]:
    """The compression peak's sensitivity to each contact parameter changed alone."""
    out = [
        "",
        f"**Sensitivity of the compression peak** (d_min = {sens['d_min'] * 1e3:g} mm, reference "
        f"{sens['reference']['peak_stress'] / 1e6:.2f} MPa)",
        "",
        "| parameter | value | peak [MPa] | peak / reference | strain at peak [‰] |",
        "|---|---|---|---|---|",
    ]
    for r in sens["rows"]:
        out.append(
            f"| {r['param']} | {r['value']:g} | {r['peak_stress'] / 1e6:.2f} | {r['peak_ratio']:.2f} | "
            f"{r['strain_at_peak'] * 1e3:.3f} |"
        )
    return out


def _gamma_table(gs: dict) -> list[str]:
    """The interaction factor γ study."""
    out = [
        "",
        f"**Interaction factor γ** (dense packing, d_min = {gs['d_min'] * 1e3:g} mm, unscaled stresses: "
        "the paper's E, c, t as they are)",
        "",
        "| γ | bond coordination | f_c [MPa] | strain at peak [‰] | f_t c=1.0 [MPa] | f_t c=2.5 [MPa] | "
        "f_t/f_c paper's sets | f_t/f_c same | ⟨n_x²⟩ comp. / tens. |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in gs["rows"]:
        out.append(
            f"| {r['gamma']:g} | {r['bond_coordination_compression']:.2f} | {r['compression'] / 1e6:.2f} | "
            f"{r['strain_at_peak'] * 1e3:.2f} | {r['tension'] / 1e6:.3f} | "
            f"{r['tension_comp_params'] / 1e6:.3f} | {r['ratio_tension_params']:.3f} | "
            f"{r['ratio_same_params']:.3f} | {r['nx2_compression']:.2f} / {r['nx2_tension']:.2f} |"
        )
    return out


def _bond_law_tables(doc: dict) -> list[str]:
    """The bond softening and contact moment studies, when the document has them."""
    out: list[str] = []
    for key, title, bonds in (("softening", "Bond softening", ""), ("moments", "Contact moments", "brittle bonds, ")):
        if key in doc:
            st = doc[key]
            out += [
                "",
                f"**{title}** (d_min = {st['d_min'] * 1e3:g} mm, {st['velocity'] * 1e3:g} mm/s, {bonds}run "
                "to 0.1 of the peak)",
                "",
                markdown_table(st),
            ]
    return out


def markdown_tables(doc: dict) -> str:
    """Markdown tables of a results document (for docs/validation.md)."""
    out = _baseline_table(doc) + _grading_table(doc) + _velocity_table(doc) + _sensitivity_table(doc["sensitivity"])
    if "scatter" in doc:
        out += ["", *ensemble_table(doc["scatter"])]
    if "gamma_study" in doc:
        out += _gamma_table(doc["gamma_study"])
    out += _bond_law_tables(doc)
    out += ["", f"Total run time {doc['total_s']:.0f} s."]
    return "\n".join(out)
