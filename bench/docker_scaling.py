"""Scaling of femdem's containers (issue 22, point 4), on the images of docker-compose.yml.

A. Wall time of scenes/demo-two-scale.toml submitted over REST to one compose stack with 1, 2
   and 4 worker containers (``--scale rve-worker=N``; the run's own wall_time_s and the client's
   submit-to-completed time), ``--repeats`` runs each; the curves are checked equal across N.
B. One broker (``femdem_protocol.broker.Broker`` in this process, backend bound on the
   gateway address of a bench network of its own) and ``--noop-workers`` worker containers on
   that network: memory per idle worker (cgroup usage minus page cache), heartbeats missed while
   idle and under load (the broker's ``workers_expired``), and jobs/s of ``client.map`` of no-op
   jobs.

    .venv/bin/python bench/docker_scaling.py [--quick] [--repeats 3] [--noop-workers 32]

Writes bench/results/docker-scaling-<date>.json. Needs the images (make test-docker builds them,
or deploy/offline-base.sh && docker-compose build). The numbers are of the host it runs on (2
cores here, shared): more worker containers than cores only share them.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "docker"))

from compose_stack import Stack, metric, wait_until  # noqa: E402

DEMO = ROOT / "scenes" / "demo-two-scale.toml"
WORKER_IMAGE = "femdem/rve-worker:0.1.0"


def _finished(stack: Stack, run_id: str):
    run = stack.api.run(run_id)
    return run if run["state"] in ("completed", "stopped", "failed", "cancelled") else None


def scaling_runs(counts: list[int], repeats: int) -> dict:
    """Part A: the demo over REST with ``counts`` worker containers, ``repeats`` runs each."""
    stack = Stack(name=f"femdembench{os.getpid()}")
    out: dict = {"scene": str(DEMO.relative_to(ROOT)), "runs": []}
    curves = {}
    try:
        stack.up(counts[0])
        for n in counts:
            stack.scale(n)
            stack.wait_ready(n)
            for r in range(repeats):
                t0 = time.monotonic()
                run_id = stack.api.submit(DEMO.read_text())
                run = wait_until(lambda: _finished(stack, run_id), 1800, f"the demo on {n} workers", every_s=0.5)
                wall = time.monotonic() - t0
                assert run["state"] == "completed", run
                points = stack.api.curve(run_id)
                curves.setdefault(n, [{k: v for k, v in p.items() if k != "wall_time_s"} for p in points])
                entry = {"workers": n, "repeat": r, "client_wall_s": round(wall, 2),
                         "run_wall_time_s": run["summary"].get("wall_time_s") if run.get("summary") else None,
                         "steps": len(points)}
                out["runs"].append(entry)
                print(json.dumps(entry), flush=True)
            out.setdefault("metrics_after", {})[n] = {
                k: metric(stack.api.metrics(), k) for k in ("femdem_workers", "femdem_broker_workers_expired")}
    finally:
        stack.down()
    ref = curves[counts[0]]
    out["curves_equal_across_worker_counts"] = all(c == ref for c in curves.values())  # bitwise, not wall_time_s
    med = {n: statistics.median(e["client_wall_s"] for e in out["runs"] if e["workers"] == n) for n in counts}
    out["median_client_wall_s"] = med
    out["speedup_vs_1"] = {n: round(med[counts[0]] / med[n], 3) for n in counts}
    return out


def _mem_bytes(container) -> int:
    """cgroup memory usage minus page cache [B] (what ``docker stats`` shows)."""
    s = container.stats(stream=False)["memory_stats"]
    st = s.get("stats", {})
    return int(s.get("usage", 0) - st.get("total_inactive_file", st.get("inactive_file", st.get("cache", 0))))


def broker_noop(n_workers: int, n_jobs: int, repeats: int, idle_s: float) -> dict:
    """Part B: one broker, ``n_workers`` worker containers, no-op jobs."""
    import docker
    from femdem_protocol.broker import Broker
    from femdem_macro.service.client import BrokerClient
    from femdem_protocol.messages import Job

    client = docker.from_env(timeout=120)
    label = {"femdem.bench": f"docker-scaling-{os.getpid()}"}
    net = client.networks.create(f"femdembench{os.getpid()}", driver="bridge", labels=label)
    containers = []
    out: dict = {"workers": n_workers}
    try:
        net.reload()
        gateway = net.attrs["IPAM"]["Config"][0]["Gateway"]
        broker = Broker("tcp://127.0.0.1:*", f"tcp://{gateway}:*").start()
        backend = broker.backend_url
        t0 = time.monotonic()
        for i in range(n_workers):
            containers.append(client.containers.run(
                WORKER_IMAGE, ["femdem", "worker", "--broker", backend, "--store", "local:/tmp/store"],
                detach=True, network=net.name, environment={"FEMDEM_INSECURE": "1"}, labels=label,
                name=f"femdembench{os.getpid()}-w{i}"))
        broker.wait_for_workers(n_workers, 600)
        out["all_registered_s"] = round(time.monotonic() - t0, 1)
        expired0 = broker.state.stats["workers_expired"]
        time.sleep(idle_s)
        mem = [_mem_bytes(c) for c in containers]
        out["idle_s"] = idle_s
        out["idle_memory_per_worker_MiB"] = {"median": round(statistics.median(mem) / 2**20, 1),
                                             "min": round(min(mem) / 2**20, 1), "max": round(max(mem) / 2**20, 1)}
        out["heartbeat_misses_idle"] = broker.state.stats["workers_expired"] - expired0
        rates, cpu = [], []
        with BrokerClient(broker.frontend_url) as bc:
            for _ in range(repeats):
                e0, c0 = broker.state.stats["workers_expired"], time.process_time()
                t = time.perf_counter()
                results = bc.map([Job(kind="noop") for _ in range(n_jobs)])
                wall = time.perf_counter() - t
                rates.append(n_jobs / wall)
                cpu.append((time.process_time() - c0) / n_jobs)
                out.setdefault("heartbeat_misses_load", []).append(broker.state.stats["workers_expired"] - e0)
                out.setdefault("workers_used", []).append(len({r.worker for r in results}))
        out["jobs"] = n_jobs
        out["jobs_per_s"] = [round(r) for r in rates]
        out["jobs_per_s_median"] = round(statistics.median(rates))
        out["broker_and_client_cpu_us_per_job_median"] = round(statistics.median(cpu) * 1e6, 1)
        out["broker_stats"] = {k: v for k, v in broker.state.stats.items() if isinstance(v, (int, float))}
        broker.stop()
    finally:
        for c in containers:
            c.remove(force=True)
        net.remove()
    return out


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="1 repeat, 8 no-op workers, fewer jobs")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--noop-workers", type=int, default=32)
    p.add_argument("--skip-runs", action="store_true", help="only part B")
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    a = p.parse_args(argv)
    repeats = 1 if a.quick else a.repeats
    doc = {"command": " ".join([Path(sys.executable).name, *sys.argv]),
           "date": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
           "host": {"cpus": os.cpu_count(), "machine": platform.machine(),
                    "loadavg_start": os.getloadavg()}}
    if not a.skip_runs:
        doc["scaling"] = scaling_runs([1, 2, 4], repeats)
    doc["broker_noop"] = broker_noop(8 if a.quick else a.noop_workers, 2000 if a.quick else 20000,
                                     repeats, 10.0 if a.quick else 30.0)
    doc["host"]["loadavg_end"] = os.getloadavg()
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / f"docker-scaling-{dt.date.today().isoformat()}{'-quick' if a.quick else ''}.json"
    path.write_text(json.dumps(doc, indent=1))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
