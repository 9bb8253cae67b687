"""DEM engine speed benchmark (not a timed test).

Single-thread particle-steps/s of the femdem_rve step loop on dense packings under slow
simple shear, for N = 400, 1600, 6400 and two gradings ("1:4" uniform 4-16 mm, and the
paper's "0.5-16mm" Fuller curve), plain friction and with every kernel effect on.
Compile time excluded (a warm-up run first), median of >= 3 runs from the same state.

Usage::

    .venv/bin/python bench/dem_bench.py [--quick] [--out DIR] [--repeats 5]
    femdem bench dem [--quick] [--out DIR | --docs]

writes ``<out>/dem-<YYYY-MM-DD>.json`` (default ``out/bench``; ``--docs``: ``bench/results``): a list of
rows with ``N``, ``grading``, ``effects``, ``particle_steps_per_s``, ``contacts_per_particle`` (active
contacts / N), ``coordination`` (2 x active / N), ``candidates_per_particle``, ``snapshot_bytes``,
``steps``, ``runs_s``.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from femdem_protocol import progress
from femdem_rve.cell import polar_path
from femdem_rve.engine import run_steps
from femdem_rve.packing import prepare_rve
from femdem_rve.params import DemParams
from femdem_rve.snapshot import encode

from ..paths import DEFAULT_OUT

__all__ = ["run_dem_bench", "bench_row", "row_count", "GRADINGS", "EFFECT_SETS", "BASE", "SHEAR_PER_STEP"]

GRADINGS = {
    "1:4": dict(d_min=4e-3, d_max=16e-3, sieve="uniform"),
    "0.5-16mm": dict(d_min=0.5e-3, d_max=16e-3, sieve=None),
}
EFFECT_SETS = {
    (): dict(viscous=False),
    ("viscous",): dict(viscous=True),
    # each optional effect alone (on top of plain friction), so the table gives each one's cost
    ("bonds",): dict(viscous=False, bonds=True, cohesion_Pa=2.5e6, tensile_Pa=1.25e6),
    ("moments",): dict(viscous=False, moments=True, rolling_beta=0.5, rolling_eta=0.5),
    ("local_damping",): dict(viscous=False, local_damping=True, local_alpha=0.05),
    ("bonds", "moments", "viscous", "local_damping"): dict(
        bonds=True,
        moments=True,
        viscous=True,
        local_damping=True,
        cohesion_Pa=2.5e6,
        tensile_Pa=1.25e6,
        rolling_beta=0.5,
        rolling_eta=0.5,
        local_alpha=0.05,
    ),
}
# shear strain per DEM step: slow enough that the (loose, mu = 18 deg) packing keeps its
# contacts under the isochoric shear (1e-6 per step liquefies it within 2 % strain)
SHEAR_PER_STEP = 1e-8
BASE = DemParams(E=380e9, ks_kn=0.2, friction_deg=18.0, density=2600.0, dt_safety=0.2)


def row_count(quick: bool) -> int:
    """Rows of :func:`run_dem_bench`: sizes x gradings x effect sets (the progress bar's total)."""
    return (2 if quick else 3) * len(GRADINGS) * len(EFFECT_SETS)


def _steps_for(n: int, quick: bool) -> int:
    total = 2_000_000 if quick else 8_000_000  # particle-steps per timed run
    return max(200, total // n)


def _packing(n: int, grading: str, seed: int = 1):
    g = GRADINGS[grading]
    prep = dataclasses.replace(BASE, bonds=True)
    # frictionless compaction: a dense packing (the benchmark shears a dense packing slowly)
    return prepare_rve(
        n,
        g["d_min"],
        g["d_max"],
        g["sieve"],
        0.4,
        1e6,
        seed,
        prep,
        max_steps=60_000,
        compaction_strain_per_step=5e-5,
        friction_deg=0.0,
    )


def bench_row(state, grading: str, effects: tuple, steps: int, repeats: int) -> dict:
    """Time ``steps`` DEM steps of slow simple shear (``SHEAR_PER_STEP``) from ``state``."""
    p = dataclasses.replace(BASE, **EFFECT_SETS[effects])
    st0 = state.copy()
    if not p.bonds:
        st0.bonded = None
    F = st0.F
    dF = np.array([[0.0, SHEAR_PER_STEP * steps], [0.0, 0.0]])
    path = polar_path(F, F + dF, st0.h0, steps)
    warm = st0.copy()
    run_steps(warm, p, n_total=min(steps, 50), h_path=path[:50])  # compile / load cache
    times = []
    out = None
    end = None
    for _ in range(repeats):
        st = st0.copy()
        t0 = time.perf_counter()
        out = run_steps(st, p, n_total=steps, h_path=path)
        times.append(time.perf_counter() - t0)
        end = st
    med = statistics.median(times)
    n = st0.n
    return dict(
        N=n,
        grading=grading,
        effects=list(effects),
        steps=steps,
        particle_steps_per_s=n * steps / med,
        us_per_step=1e6 * med / steps,
        contacts_per_particle=out["n_active"] / n,
        coordination=2.0 * out["n_active"] / n,
        candidates_per_particle=end.m / n,
        rebuilds=out["rebuilds"],
        snapshot_bytes=len(encode(end)),
        snapshot_bytes_raw=len(encode(end, compress=False)),
        runs_s=times,
    )


def run_dem_bench(quick: bool = False, out_dir: str | os.PathLike | None = None, repeats: int = 5) -> Path:
    """Run the benchmark and write ``dem-<date>.json`` into ``out_dir`` (default
    ``out/bench``); returns the path.  ``repeats`` (>= 3) timed runs per row, median."""
    out_dir = Path(out_dir) if out_dir is not None else DEFAULT_OUT / "bench"
    out_dir.mkdir(parents=True, exist_ok=True)
    sizes = (400, 1600) if quick else (400, 1600, 6400)
    repeats = max(3, int(repeats))
    load_before = os.getloadavg()
    rows = []
    for n in sizes:
        for grading in GRADINGS:
            t0 = time.perf_counter()
            state = _packing(n, grading)
            prep_s = time.perf_counter() - t0
            for effects in EFFECT_SETS:
                row = bench_row(state, grading, effects, _steps_for(n, quick), repeats)
                row["prep_s"] = prep_s
                rows.append(row)
                line = (
                    f"N={n:5d} {grading:9s} {'+'.join(effects) or 'friction':40s} "
                    f"{row['particle_steps_per_s']:.3e} particle-steps/s "
                    f"({row['us_per_step']:.1f} us/step, {row['contacts_per_particle']:.2f} "
                    f"contacts/particle, snapshot {row['snapshot_bytes']} B)"
                )
                if progress.current() is not None:
                    progress.log(line)
                    progress.advance(info=f"N={n} {grading}", steps=_steps_for(n, quick) * repeats)
                else:
                    print(line, flush=True)
    meta = dict(
        machine=platform.processor() or platform.machine(),
        python=sys.version.split()[0],
        date=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        quick=quick,
        threads=1,
        repeats=repeats,
        loadavg_before=list(load_before),
        loadavg_after=list(os.getloadavg()),
        cpus=os.cpu_count(),
    )
    for r in rows:
        r["meta"] = meta
    path = out_dir / f"dem-{_dt.date.today().isoformat()}.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
            keep = [r for r in old if r.get("engine") == "lammps"]
        except (ValueError, OSError):
            keep = []
        rows = rows + keep
    path.write_text(json.dumps(rows, indent=1))
    return path
