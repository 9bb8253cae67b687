"""Seed ensembles of the concrete specimens: the strength statistics behind ``femdem reproduce concrete``.

A 10 cm specimen holds only a few 16 mm aggregates across, so one packing is one realization of the
material: its strength scatters by about 10 % from seed to seed, and a host with other last bits (docs/
validation.md, "One source of the host differences") draws other realizations from the same seeds.
The criteria of the concrete issue (strength of about 15 MPa, f_t/f_c between 1/12 and 1/8, the grading
trend) are therefore judged on ensemble means over seeds, with their standard errors, not on one run.

Pure statistics (:func:`sample_summary`, :func:`ratio_of_means`) apart from the runs
(:func:`seed_ensemble`, which calls :func:`femdem_studies.concrete.cases.uniaxial_case`). Stresses in
Pa, strains and ratios dimensionless.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from femdem_macro.run_record import write_study_json

from .cases import COMP, TENS, parse_floats, uniaxial_case

__all__ = ["LABELS", "ensemble_table", "main", "parse_seeds", "ratio_of_means", "sample_summary", "seed_ensemble"]

# (label, test, bond parameters): the paper's compression set (c = 2.5, t = 1.25 MPa), its tension set
# (c = 1.0, t = 0.5 MPa) and the tension test with the compression set
LABELS = (
    ("compression", "compression", "comp"),
    ("tension", "tension", "tens"),
    ("tension_comp_params", "tension", "comp"),
)


def sample_summary(values: Sequence[float]) -> dict:
    """``n``, ``mean``, sample standard deviation ``std`` (n - 1; 0 for one value), standard error of
    the mean ``sem`` = std / sqrt(n), ``min`` and ``max`` of ``values`` (same unit as the values)."""
    v = [float(x) for x in values]
    n = len(v)
    if n == 0:
        raise ValueError("values: need at least one value")
    mean = math.fsum(v) / n
    std = math.sqrt(math.fsum((x - mean) ** 2 for x in v) / (n - 1)) if n > 1 else 0.0
    return {"n": n, "mean": mean, "std": std, "sem": std / math.sqrt(n), "min": min(v), "max": max(v)}


def ratio_of_means(num: Sequence[float], den: Sequence[float]) -> dict:
    """The ratio of the means ``value`` = mean(num) / mean(den) of two independent samples and its
    standard error by the delta method, ``sem`` = value·sqrt((sem_num / mean_num)² + (sem_den / mean_den)²)
    [-]; also the ratios of paired entries ``per_seed`` (num[i] / den[i])."""
    a, b = sample_summary(num), sample_summary(den)
    if b["mean"] == 0.0:
        raise ValueError("den: the mean is zero")
    r = a["mean"] / b["mean"]
    rel = math.hypot(a["sem"] / a["mean"] if a["mean"] else 0.0, b["sem"] / b["mean"])
    return {"value": r, "sem": abs(r) * rel, "per_seed": [x / y for x, y in zip(num, den)]}


def seed_ensemble(d_mins: Sequence[float], seeds: Sequence[int], velocity: float = 0.025) -> dict:
    """Compression and tension (:data:`LABELS`) for every grading ``d_min`` [m] (d_max = 16 mm) and seed,
    at ``velocity`` [m/s], as the baseline of ``femdem reproduce concrete`` (run to half the peak after
    it). Returns ``{"velocity", "seeds", "rows": [per d_min: {"d_min", "<label>": {"peaks" [Pa],
    "peak", "strain_at_peak", "nx2_broken", "d50_mass", "bond_coordination", "area_fraction" (the
    specimens' bonds per disc and disc area fraction after preparation; :func:`sample_summary` of
    each), "final_over_peak" (the last record over the peak: below 0.5 once the run reached its
    post-peak stop), "finite"},
    "ratio_tension_params", "ratio_same_params" (:func:`ratio_of_means` of the tension over the
    compression peaks)}]}``."""
    if not d_mins or not seeds:
        raise ValueError("d_mins and seeds: need at least one each")
    sets = {"comp": COMP, "tens": TENS}
    rows = []
    for dm in d_mins:
        row: dict = {"d_min": float(dm)}
        for label, mode, params in LABELS:
            cases = [uniaxial_case(mode, dm, velocity=velocity, seed=int(s), **sets[params]) for s in seeds]
            peaks = [c["peak_stress"] for c in cases]
            row[label] = {
                "peaks": peaks,
                "peak": sample_summary(peaks),
                "strain_at_peak": sample_summary([c["strain_at_peak"] for c in cases]),
                "nx2_broken": sample_summary([c["crack"]["nx2_broken"] for c in cases]),
                "d50_mass": sample_summary([c["d50_mass"] for c in cases]),
                "bond_coordination": sample_summary([c["specimen"]["bond_coordination"] for c in cases]),
                "area_fraction": sample_summary([c["specimen"]["area_fraction_final"] for c in cases]),
                "final_over_peak": [c["final_stress"] / c["peak_stress"] for c in cases],
                "finite": all(c["finite"] for c in cases),
            }
        row["ratio_tension_params"] = ratio_of_means(row["tension"]["peaks"], row["compression"]["peaks"])
        row["ratio_same_params"] = ratio_of_means(row["tension_comp_params"]["peaks"], row["compression"]["peaks"])
        rows.append(row)
    return {"velocity": float(velocity), "seeds": [int(s) for s in seeds], "rows": rows}


def ensemble_table(sc: dict) -> list[str]:
    """Markdown lines of the seed ensemble (:func:`seed_ensemble`; the
    three-seed ``scatter`` of results files before 2026-12-19 as it was)."""
    if "rows" not in sc:
        out = [
            f"**Seed scatter** (d_min = {sc['d_min'] * 1e3:g} mm, seeds 1-3)",
            "",
            "| test | peaks [MPa] | mean ± std [MPa] | ⟨n_x²⟩ broken |",
            "|---|---|---|---|",
        ]
        for m in ("compression", "tension", "tension_comp_params"):
            out.append(
                f"| {m} | {', '.join(f'{q / 1e6:.2f}' for q in sc[m]['peaks'])} | "
                f"{sc[m]['mean'] / 1e6:.2f} ± {sc[m]['std'] / 1e6:.2f} | "
                f"{', '.join(f'{q:.2f}' for q in sc[m]['nx2_broken'])} |"
            )
        return out + [
            "",
            "f_t/f_c per seed: same parameters "
            + ", ".join(f"{q:.3f}" for q in sc["ratio_same_params"])
            + "; paper's sets "
            + ", ".join(f"{q:.3f}" for q in sc["ratio_tension_params"]),
        ]
    seeds = sc["seeds"]
    out = [
        f"**Seed ensemble** (seeds {seeds[0]}–{seeds[-1]}, {sc['velocity'] * 1e3:g} mm/s; mean ± sample std, "
        "(min–max); f_t/f_c = ratio of the means ± its standard error)",
        "",
        "| d_min [mm] | d50 by mass [mm] | f_c [MPa] | strain at peak [‰] | f_t c=1.0 [MPa] | f_t c=2.5 [MPa] | "
        "f_t/f_c paper's sets | f_t/f_c same | ⟨n_x²⟩ broken comp. / tens. | post-peak < 0.5 peak |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def ms(st: dict, scale: float = 1e-6, f: str = ".2f") -> str:
        return f"{st['mean'] * scale:{f}} ± {st['std'] * scale:{f}} ({st['min'] * scale:{f}}–{st['max'] * scale:{f}})"

    for r in sc["rows"]:
        c, t, ts = r["compression"], r["tension"], r["tension_comp_params"]
        reached = sum(q < 0.5 for k in (c, t) for q in k["final_over_peak"])
        out.append(
            f"| {r['d_min'] * 1e3:g} | {c['d50_mass']['mean'] * 1e3:.2f} | {ms(c['peak'])} | "
            f"{c['strain_at_peak']['mean'] * 1e3:.2f} ± {c['strain_at_peak']['std'] * 1e3:.2f} | "
            f"{ms(t['peak'])} | {ms(ts['peak'])} | "
            f"{r['ratio_tension_params']['value']:.3f} ± {r['ratio_tension_params']['sem']:.3f} | "
            f"{r['ratio_same_params']['value']:.3f} ± {r['ratio_same_params']['sem']:.3f} | "
            f"{c['nx2_broken']['mean']:.2f} / {t['nx2_broken']['mean']:.2f} | "
            f"{reached}/{len(c['final_over_peak']) + len(t['final_over_peak'])}"
            + ("" if c["finite"] and t["finite"] else ", NOT FINITE")
            + " |"
        )
    return out


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"1-8"`` (a range, both ends included), ``"1,3,5"`` or a mix (``"1-3,7"``)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.strip().partition("-")
            a, b = int(lo), int(hi) if hi else int(lo)
            if b < a:
                raise ValueError
            seeds.extend(range(a, b + 1))
    except ValueError:
        raise ValueError(f"seeds: expected e.g. '1-8' or '1,3,5' (non-negative integers), got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"seeds: expected non-negative integers, got {text!r}")
    return seeds


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m femdem_studies.concrete.ensemble``: one seed ensemble at a chosen velocity and gradings
    (e.g. the quasi-static side of the strength ratio: ``--velocity 2.5e-3``), written as a results file
    (inputs, seeds, software versions) and printed as the validation page's table."""
    ap = argparse.ArgumentParser(prog="python -m femdem_studies.concrete.ensemble", description=main.__doc__)
    ap.add_argument(
        "--d-min",
        default="0.5e-3",
        help="smallest aggregate diameter(s) [m], comma-separated (d_max = 16 mm); default 0.5e-3",
    )
    ap.add_argument("--seeds", default="1-8", help="seeds, e.g. 1-8 or 1,3,5; default 1-8")
    ap.add_argument("--velocity", type=float, default=0.025, help="platen velocity [m/s]; default 0.025")
    ap.add_argument("--out", type=Path, required=True, help="results JSON to write")
    a = ap.parse_args(argv)
    try:  # all input checked before the first specimen is prepared (minutes)
        seeds = parse_seeds(a.seeds)
        d_mins = parse_floats(a.d_min, "d-min")
        if not all(0 < d < 16e-3 for d in d_mins):
            raise ValueError(f"d-min: every diameter must be in (0, 0.016) m (d_max = 16 mm), got {a.d_min!r}")
        if not (a.velocity > 0 and math.isfinite(a.velocity)):
            raise ValueError(f"velocity: must be a finite speed > 0 m/s, got {a.velocity!r}")
    except ValueError as exc:
        ap.error(str(exc))
    t0 = time.perf_counter()
    doc = seed_ensemble(d_mins, seeds, velocity=a.velocity)
    doc["wall_s"] = time.perf_counter() - t0
    doc["command"] = " ".join(
        ["python -m femdem_studies.concrete.ensemble", *(argv if argv is not None else sys.argv[1:])]
    )
    write_study_json(a.out, doc)
    print("\n".join(ensemble_table(doc)))
    print(f"wrote {a.out} ({doc['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
