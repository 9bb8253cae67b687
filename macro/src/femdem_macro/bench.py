"""``femdem bench NAME``: the benchmarks of the driver side, results under ``bench/results/``."""

from __future__ import annotations

import json

from rich.console import Console

__all__ = ["bench_cli"]


def bench_cli(name: str, *, quick: bool = False) -> int:
    """Run benchmark ``name`` ('service', 'accuracy', 'hard'); exit status for the CLI."""
    con = Console(stderr=True)
    if name == "service":
        from .bench_service import run_service_bench

        with con.status("service benchmark: broker throughput, per-job overhead, DEM speed-up"):
            res = run_service_bench(quick=quick)
        keys = ("broker_jobs_per_s", "per_job_overhead_s", "overhead_fraction", "speedup_2_workers")
        print(json.dumps({k: res.get(k) for k in keys}, indent=1))
        print(f"results: bench/results/service-{res['date']}.json")
        return 0
    if name == "hard":
        from pathlib import Path

        from .bench_hard import run_hard_bench

        out = Path("bench") / "results"
        with con.status("hard cases (issue 9): tension, avalanche, time step, extremes, ε sweep, restart, ..."):
            res = run_hard_bench(quick, out)
        print(json.dumps(res, indent=1))
        print(f"results: {out}/hard-<case>.json")
        return 0 if all(res["passed"].values()) else 1
    con.print(f"[red]error:[/] the '{name}' benchmark is not available in this version "
              "(see the open issues: accuracy study #8, hard cases #9)")
    return 2
