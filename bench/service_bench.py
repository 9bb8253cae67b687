"""Service benchmark (not a timed test); the code lives in :mod:`femdem_macro.bench_service`.

Usage::

    .venv/bin/python bench/service_bench.py [--quick] [--out DIR]      # or: femdem bench service

Writes ``bench/results/service-<YYYY-MM-DD>.json``.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

os.chdir(Path(__file__).resolve().parents[1])

from femdem_macro.bench_service import main, run_service_bench  # noqa: E402,F401

if __name__ == "__main__":
    sys.exit(main())
