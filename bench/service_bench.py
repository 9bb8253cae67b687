"""Service benchmark (not a timed test); the code lives in :mod:`femdem_studies.bench.service`.

Usage::

    .venv/bin/python bench/service_bench.py [--quick] [--out DIR]      # or: femdem bench service

Writes ``bench/results/service-<YYYY-MM-DD>.json``.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

os.chdir(Path(__file__).resolve().parents[1])

from femdem_studies.bench.service import main, run_service_bench  # noqa: E402,F401

if __name__ == "__main__":
    # this script regenerates the repository's bench/results (femdem bench service: out/bench unless --docs)
    sys.exit(main(sys.argv[1:] if "--out" in sys.argv else [*sys.argv[1:], "--out", "bench/results"]))
