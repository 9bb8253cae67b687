"""A/B of the broker's ``hold_results`` (issue 20: a result is forwarded only once its worker is
heard again after it): no-op job throughput (2 local workers, maps of 5000 jobs) and the round
trip of one job sent alone, with the hold on and off, alternating in one process.

Run: ``.venv/bin/python bench/hold_results_ab.py [--rounds 3]``; writes
``bench/results/hold-results-ab-<date>.json``. Numbers depend on the host's load (recorded).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import os
import statistics
import time
from pathlib import Path

from femdem_macro.run_record import write_study_json
from femdem_macro.service import BrokerClient, LocalPool
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol.messages import Job

WORKER_ARGS = ["--no-warmup"]


def measure(hold: bool, n_jobs: int, n_single: int) -> dict:
    with Broker(config=BrokerConfig(hold_results=hold)) as broker, \
            LocalPool(2, broker.backend_url, None, worker_args=WORKER_ARGS):
        broker.wait_for_workers(2, 60)
        with BrokerClient(broker.frontend_url) as client:
            client.map([Job(kind="noop") for _ in range(200)])  # warm up
            t0 = time.perf_counter()
            client.map([Job(kind="noop") for _ in range(n_jobs)])
            rate = n_jobs / (time.perf_counter() - t0)
            single = []
            for _ in range(n_single):
                t0 = time.perf_counter()
                client.map([Job(kind="noop", params={"sleep_s": 0.001})])
                single.append(time.perf_counter() - t0)
    return {"jobs_per_s": rate, "single_job_round_trip_s": statistics.median(single)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=5000)
    ap.add_argument("--single", type=int, default=100)
    a = ap.parse_args()
    load = os.getloadavg()
    runs = {"on": [], "off": []}
    for _ in range(a.rounds):
        for hold in (True, False):
            runs["on" if hold else "off"].append(measure(hold, a.jobs, a.single))
    summary = {k: {m: statistics.median(r[m] for r in v) for m in v[0]} for k, v in runs.items()}
    out = Path("bench/results") / f"hold-results-ab-{_dt.date.today().isoformat()}.json"
    write_study_json(out, {"command": "python bench/hold_results_ab.py " + f"--rounds {a.rounds}",
                           "load_average_start": load, "runs": runs, "median": summary})
    print(summary)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
