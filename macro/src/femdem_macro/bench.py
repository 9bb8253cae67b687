"""``femdem bench NAME``: the benchmarks of the driver side, results under ``bench/results/``.

Every benchmark runs under one progress bar (:mod:`femdem_protocol.progress`) and ends with the
summary line (steps, wall time, core-seconds); the benchmark code advances the bar with
:func:`femdem_protocol.progress.advance`.
"""

from __future__ import annotations

import importlib.util
import json

from rich.console import Console

from femdem_protocol.progress import command_progress

__all__ = ["bench_cli"]

NAMES = ("service", "accuracy", "hard")


def bench_cli(name: str, *, quick: bool = False) -> int:
    """Run benchmark ``name`` ('service', 'accuracy', 'hard'); exit status for the CLI."""
    con = Console(stderr=True)
    if name not in NAMES or (name == "accuracy" and importlib.util.find_spec("femdem_macro.bench_accuracy") is None):
        if name == "accuracy":
            con.print(f"[red]error:[/] the '{name}' benchmark is not available in this version "
                      "(see the open issues: accuracy study #8)")
        return 2
    with command_progress(f"femdem bench {name}{' --quick' if quick else ''}", None, console=con) as bar:
        return _run(name, quick, bar)


def _run(name: str, quick: bool, bar) -> int:
    if name == "service":
        from .bench_service import run_service_bench

        bar.unit = "phases"
        res = run_service_bench(quick=quick)
        keys = ("broker_jobs_per_s", "per_job_overhead_s", "overhead_fraction", "speedup_2_workers")
        print(json.dumps({k: res.get(k) for k in keys}, indent=1))
        print(f"results: bench/results/service-{res['date']}.json")
        return 0
    if name == "hard":
        from pathlib import Path

        from .bench_hard import CASE_FUNCTIONS, run_hard_bench

        out = Path("bench") / "results"
        bar.set_total(len(CASE_FUNCTIONS))
        res = run_hard_bench(quick, out)
        print(json.dumps(res, indent=1))
        print(f"results: {out}/hard-<case>.json")
        return 0 if all(res["passed"].values()) else 1
    from .bench_accuracy import run_accuracy_bench  # the study advances the bar itself

    bar.unit = "runs"
    res = run_accuracy_bench(quick=quick)
    for key in ("results", "doc"):
        if isinstance(res, dict) and res.get(key):
            print(f"{key}: {res[key]}")
    return 0 if not isinstance(res, dict) or res.get("ok", True) else 1
