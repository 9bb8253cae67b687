"""The broker port's limits and CURVE, measured (issue 20, item 7; not a timed test).

Usage::

    .venv/bin/python bench/broker_port_bench.py [--jobs 3000] [--repeats 5] [--frame-mib 256]

1. ``noop`` jobs through a broker thread and one local worker process, plain TCP against CURVE
   (both sides of the backend encrypted; the frontend is in-process): median jobs/s of ``repeats``
   maps of ``jobs`` jobs each, interleaved.
2. Peak RSS (VmHWM) of a standalone broker process (``python -m femdem_protocol.broker``) before and
   after one frame of ``frame-mib`` MiB on its worker port, with the default ``ZMQ_MAXMSGSIZE``
   (message limit 64 MiB + 1 MiB) and with the cap lifted above the frame (``--max-frame-bytes``
   2^40: what the broker did before the cap).

Writes ``bench/results/broker-port-<YYYY-MM-DD>.json``.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import zmq
import zmq.utils.monitor

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def throughput(jobs: int, repeats: int) -> dict:
    from femdem_macro.service import LocalPool
    from femdem_protocol.broker import Broker, BrokerConfig
    from femdem_macro.service.client import BrokerClient
    from femdem_protocol import curve
    from femdem_protocol.messages import Job

    batch = [Job(kind="noop", dF=np.eye(2)[None]) for _ in range(jobs)]
    rates: dict[str, list[float]] = {"plain": [], "curve": []}
    setups = {}
    for mode in ("plain", "curve"):
        keys = curve.ephemeral() if mode == "curve" else None
        b = Broker("inproc://bench-" + mode, config=BrokerConfig(heartbeat_s=0.5), curve=keys).start()
        pool = LocalPool(1, b.backend_url, None, worker_args=["--no-warmup", "--heartbeat-s", "0.5"], curve=keys).start()
        b.wait_for_workers(1, 120)
        setups[mode] = (b, pool, BrokerClient(b.frontend_url))
    try:
        for mode in ("plain", "curve"):
            setups[mode][2].map(batch[:200])  # warm
        for _ in range(repeats):
            for mode in ("plain", "curve"):
                t0 = time.perf_counter()
                setups[mode][2].map(batch)
                rates[mode].append(jobs / (time.perf_counter() - t0))
    finally:
        for b, pool, client in setups.values():
            client.close()
            pool.stop()
            b.stop()
    med = {m: statistics.median(r) for m, r in rates.items()}
    return {"jobs_per_map": jobs, "repeats": repeats, "jobs_per_s": rates, "median_jobs_per_s": med,
            "curve_over_plain": med["curve"] / med["plain"]}


def _hwm_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    raise RuntimeError("no VmHWM")


def _probe(sock: zmq.Socket) -> None:
    sock.send_multipart([msgpack.packb({"op": "probe", "v": [1, 0], "id": "p"})])
    if not sock.poll(60_000):
        raise RuntimeError("broker did not answer")
    sock.recv_multipart()


def _monitor(ctx: zmq.Context, sock: zmq.Socket) -> zmq.Socket:
    """A PAIR receiving ``sock``'s events, on a fresh address (libzmq unbinds old ones lazily)."""
    import uuid

    addr = f"inproc://monitor-{uuid.uuid4().hex}"
    sock.monitor(addr, zmq.EVENT_ALL)
    mon = ctx.socket(zmq.PAIR)
    mon.connect(addr)
    return mon


def peak_rss(frame_mib: int, max_frame_bytes: int | None) -> dict:
    front, back = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "femdem_protocol.broker", "--frontend", f"tcp://127.0.0.1:{front}",
           "--backend", f"tcp://127.0.0.1:{back}", "--insecure"]
    if max_frame_bytes:
        cmd += ["--max-frame-bytes", str(max_frame_bytes)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = zmq.Context.instance()
    sock = ctx.socket(zmq.DEALER)
    sock.setsockopt(zmq.LINGER, 0)
    mon = _monitor(ctx, sock)
    try:
        sock.connect(f"tcp://127.0.0.1:{back}")
        _probe(sock)
        before = _hwm_kb(proc.pid)
        sock.send(b"\0" * (frame_mib << 20), copy=False)
        disconnected = False
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # either libzmq cuts us off, or the broker answers (oversized)
            if mon.poll(50) and zmq.utils.monitor.recv_monitor_message(mon)["event"] == zmq.EVENT_DISCONNECTED:
                disconnected = True
                break
            if sock.poll(50):
                sock.recv_multipart()
                break
        time.sleep(0.5)
        after = _hwm_kb(proc.pid)
        return {"max_frame_bytes": max_frame_bytes or "default", "frame_mib": frame_mib,
                "peer_disconnected": disconnected, "peak_rss_mib_before": round(before / 1024, 1),
                "peak_rss_mib_after": round(after / 1024, 1), "growth_mib": round((after - before) / 1024, 1)}
    finally:
        mon.close(0)
        sock.close(0)
        proc.terminate()
        proc.wait(20)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=3000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--frame-mib", type=int, default=256)
    p.add_argument("--out", type=Path, default=ROOT / "bench" / "results")
    a = p.parse_args()
    doc = {"command": " ".join([Path(sys.executable).name, *sys.argv]), "date": dt.date.today().isoformat(),
           "host": {"cpus": os.cpu_count(), "note": "shared, loaded 2-core host"},
           "throughput": throughput(a.jobs, a.repeats),
           "oversized_frame": [peak_rss(a.frame_mib, None), peak_rss(a.frame_mib, 1 << 40)]}
    a.out.mkdir(parents=True, exist_ok=True)
    path = a.out / f"broker-port-{doc['date']}.json"
    path.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(doc, indent=2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
