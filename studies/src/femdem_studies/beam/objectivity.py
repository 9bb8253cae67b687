r"""Mesh objectivity of the small notched beam (issue 25 point 4), with an analytic softening material.

The paper's small beam (D = 80 mm, L = 320 mm, span 240 mm, notch 8 × 3 mm, b = 40 mm; the half
model, plates) meshed with a process-zone band of uniform Q4 elements of size h
(:func:`femdem_macro.fe.beam.notched_beam`), its material local exponential damage driven by the
tensile strain (:class:`~femdem_macro.materials.crack_band.DamagePerPoint`, E = 30 GPa, ν = 0.2,
f_t = E κ₀ = 3 MPa, G_f = 100 J/m²), with κ_f set per Gauss point by one of the rules

* ``local``: κ_f of the coarsest mesh's crack band everywhere (no regularization: the energy falls
  with h, the known pathology);
* ``band``: the crack band, g_f h_e = G_f with h_e = √(element area) (Bažant & Oh 1983);
* ``coupled-volume``: g_f s = G_f with s = √(w det J) the Gauss point's coupled cell side, the
  analytic analogue of an RVE of that side that dissipates G_f s per crack (Gitman et al. 2008).

Per run: the peak load P_max (N), the external work ∫P dδ and the dissipated energy D = W − Ψ to
the end (J, :mod:`femdem_macro.fe.energy`), the curve with Ψ per point. Every pair of meshes of a
rule is compared to the end of its shorter run (a run stops early when a fully damaged element
leaves the tangent singular): peak within 5 %, D within 10 % (the issue's criteria)::

    python -m femdem_studies.beam.objectivity --quick   # h = 1.5, 0.75 mm, larger steps, into out/
    python -m femdem_studies.beam.objectivity --docs    # h = 1.5, 0.75, 0.5 mm: bench/results, docs/figures
"""

from __future__ import annotations

import argparse
import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from femdem_macro.fe import NewtonSettings, SteppingSettings, run
from femdem_macro.fe.beam import beam_point, notched_beam
from femdem_macro.fe.beam_mesh import BeamGeometry, notched_beam_mesh
from femdem_macro.fe.coupled_volume import coupled_cell_sides, element_sizes, represented_areas
from femdem_macro.fe.energy import dissipated_energy, secant_stored_energy
from femdem_macro.materials import lame
from femdem_macro.materials.crack_band import DamagePerPoint, crack_band_kappa_f
from femdem_macro.run_record import software_versions

from ..figures import save_figure
from ..paths import output_dirs

__all__ = ["CONCRETE", "RULES", "CRITERIA", "kappa_f_of", "measures", "run_beam", "compare", "plot", "main"]

#: the analytic concrete: Pa, -, Pa, J/m²
CONCRETE = {"E": 30.0e9, "nu": 0.2, "f_t": 3.0e6, "G_f": 100.0}
RULES = ("local", "band", "coupled-volume")
RESULT = "beam-objectivity-2026-12-24.json"
RESULT_QUICK = "beam-objectivity-quick-2026-12-24.json"
DEFLECTION = 4.0e-4  # m: the end of every run (the load is then below 10 % of its peak)
#: the issue's criteria between two meshes: |P_max ratio − 1| and |D ratio − 1|
CRITERIA = {"peak": 0.05, "dissipated": 0.10}
#: the modules the study runs (their git state goes into the record)
SOURCES = (
    "studies/src/femdem_studies/beam/objectivity.py",
    "macro/src/femdem_macro/fe/beam.py",
    "macro/src/femdem_macro/fe/beam_mesh.py",
    "macro/src/femdem_macro/fe/cmod.py",
    "macro/src/femdem_macro/fe/coupled_volume.py",
    "macro/src/femdem_macro/fe/energy.py",
    "macro/src/femdem_macro/materials/crack_band.py",
    "macro/src/femdem_macro/materials/damage.py",
)


def kappa_f_of(rule: str, areas: np.ndarray, h_ref: float) -> np.ndarray:
    """κ_f per Gauss point, shape (n_gp,), for ``rule`` (module docstring); ``areas`` (n_el, n_q) m²,
    ``h_ref`` (m) the band width of the ``local`` rule."""
    E, nu, ft, Gf = (CONCRETE[k] for k in ("E", "nu", "f_t", "G_f"))
    lam, mu = lame(E, nu)
    M, k0 = lam + 2 * mu, ft / E
    n_q = areas.shape[1]
    if rule == "local":
        return np.full(areas.size, float(crack_band_kappa_f(Gf, h_ref, M, k0)))
    if rule == "band":
        return np.repeat(crack_band_kappa_f(Gf, element_sizes(areas), M, k0), n_q)
    if rule == "coupled-volume":
        return np.asarray(crack_band_kappa_f(Gf, coupled_cell_sides(areas), M, k0)).ravel()
    raise ValueError(f"rule must be one of {RULES}, got {rule!r}")


def measures(curve: dict, upto: float | None = None, along: str = "deflection") -> dict:
    """Peak load (N), its deflection and CMOD (m), load at the end over the peak, external work
    W = ∫P dδ and dissipation D = W − Ψ (J) of a recorded ``curve`` (lists ``load``, ``deflection``,
    ``cmod`` (m) and ``stored_energy`` Ψ (J) per point, from 0): to its last point, or to
    ``along`` = ``upto`` (m; P, δ and Ψ interpolated linearly between the points, W by the trapezoid
    of the partial segment; ``along``, the controlled quantity, must not decrease). Pure, so a
    record's numbers are recomputed from its curves."""
    P, d = np.asarray(curve["load"], dtype=float), np.asarray(curve["deflection"], dtype=float)
    psi = np.asarray(curve["stored_energy"], dtype=float)
    x = np.asarray(curve[along], dtype=float)
    W = np.concatenate([[0.0], np.cumsum(0.5 * (P[1:] + P[:-1]) * np.diff(d))])
    if upto is None or upto >= x[-1]:
        n, end = x.size, float(x[-1])
        W_end, psi_end, P_end = float(W[-1]), float(psi[-1]), float(P[-1])
    else:
        if np.any(np.diff(x) < 0):
            raise ValueError(f"measures: {along} decreases along the curve; it cannot be cut at {upto:g} m")
        n, end = int(np.searchsorted(x, upto, side="right")), float(upto)
        psi_end, P_end, d_end = (float(np.interp(upto, x, v)) for v in (psi, P, d))
        W_end = float(W[n - 1] + 0.5 * (P[n - 1] + P_end) * (d_end - d[n - 1]))  # P linear on the segment
    k = int(np.argmax(P[:n]))
    return {
        "to_" + along + "_m": end,
        "peak_load_N": float(P[k]),
        "deflection_at_peak_m": float(d[k]),
        "cmod_at_peak_m": float(curve["cmod"][k]),
        "end_load_over_peak": P_end / float(P[k]),
        "external_work_J": W_end,
        "stored_energy_J": psi_end,
        "dissipated_energy_J": dissipated_energy(W_end, psi_end),
    }


def run_beam(
    h: float,
    rule: str,
    h_ref: float,
    *,
    dt_max: float = 0.01,
    control: str = "displacement",
    coarse: float = 0.012,
    end: float = DEFLECTION,
    newton: NewtonSettings | None = None,
) -> dict:
    """One run of the half beam with zone elements of size ``h`` (m), rows at most ``coarse`` (m)
    away from the band, to the deflection ``end`` (m; CMOD control: to a CMOD of 1.4 ``end``); its
    measures (module docstring). ``newton``: default full Newton, 25 iterations at most."""
    g = BeamGeometry(h=h, coarse=coarse)
    E, nu, ft = (CONCRETE[k] for k in ("E", "nu", "f_t"))
    lam, mu = lame(E, nu)
    mesh = notched_beam_mesh(g, "quad4", True)
    areas, _ = represented_areas(mesh)
    kf = kappa_f_of(rule, areas, h_ref)
    material = DamagePerPoint(lam, mu, np.full(areas.size, ft / E), kf, strain="tension")
    problem, beam = notched_beam(
        material,
        g,
        half=True,
        element="quad4",
        control=control,
        cmod=1.4 * end,
        deflection=end,
        stepping=SteppingSettings(dt=0.25 * dt_max, dt_max=dt_max, dt_min=1e-6),
        newton=newton or NewtonSettings(max_iter=25),
    )
    t0 = time.perf_counter()
    res = run(problem)
    wall = time.perf_counter() - t0
    pts = [{"cmod": 0.0, "load": 0.0, "deflection": 0.0}] + [beam_point(r, beam) for r in res.steps]
    curve = {key: [p[key] for p in pts] for key in ("cmod", "deflection", "load")}
    # Ψ of the half model per metre, times the thickness and the two halves: J
    scale = beam.thickness * beam.load_factor
    curve["stored_energy"] = [0.0] + [
        secant_stored_energy(r.gauss["P"], r.gauss["F"], areas.ravel()) * scale for r in res.steps
    ]
    m = measures(curve, along=_along(control))
    ligament = g.depth - g.notch_depth
    return {
        "h": h,
        "rule": rule,
        "control": control,
        "n_elements": mesh.n_elements,
        "n_gauss_points": int(areas.size),
        "kappa_f_zone": float(np.mean(kf[np.isclose(areas.ravel(), 0.25 * h * h, rtol=1e-9)])),
        "steps": len(res.steps),
        "stop": res.stop,
        "reached_end": bool(res.stop.get("completed")),
        "wall_time_s": wall,
        **m,
        "dissipated_over_Gf_b_ligament": m["dissipated_energy_J"] / (CONCRETE["G_f"] * beam.thickness * ligament),
        "curve": curve,
    }


def _along(control: str) -> str:
    return "deflection" if control == "displacement" else "cmod"


def compare(runs: list[dict]) -> list[dict]:
    """Per rule, every pair of meshes (the finer against the coarser), both to the end of the shorter
    of the two (a run stopped early, e.g. on a singular tangent once an element has lost all its
    stiffness, is compared where it stopped): peaks and D (:func:`measures`), their ratios minus 1,
    and the issue's criteria (:data:`CRITERIA`: peak within 5 %, D within 10 %)."""
    out = []
    for rule in dict.fromkeys(r["rule"] for r in runs):
        rr = sorted((r for r in runs if r["rule"] == rule), key=lambda r: -r["h"])
        for i, coarse in enumerate(rr):
            for fine in rr[i + 1 :]:
                along = _along(coarse["control"])
                key = "to_" + along + "_m"
                end = min(coarse[key], fine[key])
                mc, mf = (measures(r["curve"], end, along) for r in (coarse, fine))
                dp = mf["peak_load_N"] / mc["peak_load_N"] - 1
                dD = mf["dissipated_energy_J"] / mc["dissipated_energy_J"] - 1
                out.append(
                    {
                        "rule": rule,
                        "h_coarse": coarse["h"],
                        "h_fine": fine["h"],
                        key: end,
                        "peak_coarse_N": mc["peak_load_N"],
                        "peak_fine_N": mf["peak_load_N"],
                        "dissipated_coarse_J": mc["dissipated_energy_J"],
                        "dissipated_fine_J": mf["dissipated_energy_J"],
                        "peak_rel_diff": dp,
                        "dissipated_rel_diff": dD,
                        "peak_within_5pc": bool(abs(dp) <= CRITERIA["peak"]),
                        "dissipated_within_10pc": bool(abs(dD) <= CRITERIA["dissipated"]),
                    }
                )
    return out


def _sources_state() -> dict:
    """``git status --porcelain`` of :data:`SOURCES` ('' = as committed; None: no git)."""
    try:
        root = Path(__file__).resolve().parents[4]
        cmd = ["git", "-C", str(root), "status", "--porcelain", "--", *SOURCES]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=10)
    except OSError:
        return {"status": None}
    return {"status": out.stdout.strip(), "clean": out.returncode == 0 and not out.stdout.strip()}


def plot(record: dict, path: Path) -> Path:
    """Load-deflection curves of every run, one panel per rule: ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rules = list(dict.fromkeys(r["rule"] for r in record["runs"]))
    fig, axes = plt.subplots(1, len(rules), figsize=(4.2 * len(rules), 3.4), sharey=True, squeeze=False)
    for ax, rule in zip(axes[0], rules):
        for r in (r for r in record["runs"] if r["rule"] == rule):
            c = r["curve"]
            label = f"h = {r['h'] * 1e3:.2f} mm: D = {r['dissipated_energy_J']:.3f} J"
            ax.plot(np.array(c["deflection"]) * 1e3, np.array(c["load"]) * 1e-3, label=label)
        ax.set_title(rule)
        ax.set_xlabel("deflection δ [mm]")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("load P [kN]")
    return save_figure(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="h = 1.5 and 0.75 mm only, larger steps")
    ap.add_argument("--control", choices=("displacement", "cmod"), default="displacement")
    ap.add_argument("--out", type=Path, default=None, help="results folder (default out/beam-objectivity)")
    ap.add_argument("--docs", action="store_true", help=f"write bench/results/{RESULT}")
    ap.add_argument("--replot", action="store_true", help=f"only redraw the figure from {RESULT}")
    a = ap.parse_args(argv)
    dirs = output_dirs("beam-objectivity", a.out, a.docs)
    figure = dirs.figures / "beam-objectivity.png"
    if a.replot:
        print(plot(json.loads((dirs.results / RESULT).read_text()), figure))
        return 0
    hs = (1.5e-3, 0.75e-3) if a.quick else (1.5e-3, 0.75e-3, 0.5e-3)
    rules = RULES
    dt_max = 0.02 if a.quick else 0.01
    runs: list[dict[str, Any]] = []
    for rule in rules:
        for h in hs:
            r = run_beam(h, rule, hs[0], dt_max=dt_max, control=a.control)
            runs.append(r)
            print(
                f"{rule:15s} h = {h * 1e3:.2f} mm: {r['n_elements']} elements, {r['steps']} steps, "
                f"{r['wall_time_s']:.0f} s; P_max = {r['peak_load_N']:.1f} N, D = {r['dissipated_energy_J']:.4f} J "
                f"({r['dissipated_over_Gf_b_ligament']:.3f} G_f b (D - a0)), "
                f"P_end/P_max = {r['end_load_over_peak']:.3f}"
                + (
                    ""
                    if r["reached_end"]
                    else f"; stopped at {r['to_' + _along(a.control) + '_m'] * 1e3:.3f} mm: {r['stop']['reason']}"
                ),
                flush=True,
            )
    comparison = compare(runs)
    record: dict[str, Any] = {
        "study": "beam-objectivity",
        "command": "python -m femdem_studies.beam.objectivity"
        + (" --quick" if a.quick else "")
        + (" --docs" if a.docs else ""),
        "material": {"model": "DamagePerPoint (exponential damage, tensile equivalent strain)", **CONCRETE},
        "beam": {"D": 0.08, "L": 0.32, "span": 0.24, "notch": [0.008, 0.003], "b": 0.04, "half_model": True},
        "end_deflection_m": DEFLECTION,
        "inputs": {
            "h_m": list(hs),
            "rules": list(rules),
            "h_ref_local_m": hs[0],
            "control": a.control,
            "element": "quad4, 2x2 Gauss points",
            "stepping": {"dt": 0.25 * dt_max, "dt_max": dt_max, "dt_min": 1e-6},
            "newton_max_iter": 25,
        },
        "criteria": CRITERIA,
        "versions": software_versions(),
        "sources": _sources_state(),
        "runs": runs,
        "comparison": comparison,
    }
    dirs.results.mkdir(parents=True, exist_ok=True)
    path = dirs.results / (RESULT_QUICK if a.quick else RESULT)
    path.write_text(json.dumps(record, indent=1))
    print(plot(record, figure))
    for c in comparison:
        end = c["to_" + _along(a.control) + "_m"]
        print(
            f"{c['rule']:15s} {c['h_coarse'] * 1e3:.2f} -> {c['h_fine'] * 1e3:.2f} mm (to {end * 1e3:.3f} mm): "
            f"peak {100 * c['peak_rel_diff']:+.2f} %, D {100 * c['dissipated_rel_diff']:+.2f} %"
        )
    print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
