"""DEM engine speed benchmark (not a timed test); the code lives in :mod:`femdem_studies.bench.dem`.

Usage::

    .venv/bin/python bench/dem_bench.py [--quick] [--out DIR] [--repeats 5]

or from Python ``run_dem_bench(quick, out_dir) -> path``; writes
``bench/results/dem-<YYYY-MM-DD>.json`` (see :mod:`femdem_studies.bench.dem` for the rows).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from femdem_studies.bench.dem import BASE, EFFECT_SETS, GRADINGS, _packing, bench_row  # noqa: E402,F401
from femdem_studies.bench.dem import run_dem_bench as _run  # noqa: E402

RESULTS = Path(__file__).parent / "results"


def run_dem_bench(quick: bool = False, out_dir=None, repeats: int = 5) -> Path:
    """Run the DEM benchmark; ``out_dir`` defaults to ``bench/results`` next to this file."""
    return _run(quick, RESULTS if out_dir is None else out_dir, repeats)


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description="femdem DEM engine speed benchmark")
    ap.add_argument("--quick", action="store_true", help="N = 400, 1600 and shorter runs")
    ap.add_argument("--out", default=None, help="output directory (default bench/results)")
    ap.add_argument("--repeats", type=int, default=5, help="timed runs per row (median)")
    a = ap.parse_args(argv)
    print(run_dem_bench(a.quick, a.out, a.repeats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
