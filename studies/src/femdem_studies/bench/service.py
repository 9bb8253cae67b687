"""Service benchmark: broker throughput with no-op jobs, per-job overhead with a 50 kB snapshot,
the overhead of ``dem`` jobs as a fraction of their DEM time with its split per stage
(:func:`stage_ledger`), and the 2-worker speed-up.

Writes ``service-<YYYY-MM-DD>.json`` into the folder it is given (``femdem bench service``: ``out/bench``,
``--out DIR`` or ``--docs`` for ``bench/results``). Run::

    .venv/bin/python bench/service_bench.py [--quick]

Numbers depend on the machine load: the load average at the start is recorded with the results.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from femdem_macro.run_record import write_study_json
from femdem_macro.service import BrokerClient, LocalPool
from femdem_protocol import keys as K
from femdem_protocol import progress
from femdem_protocol.broker import Broker
from femdem_protocol.messages import Job, Result
from femdem_protocol.store import open_store
from femdem_protocol.wire import decode, encode

from ..paths import DEFAULT_OUT

__all__ = ["run_service_bench"]

SCENES = Path("scenes")  # the repository's scenes, from the working directory (the repository root)
SNAPSHOT_BYTES = 50_000
WORKER_ARGS = ["--no-warmup", "--prefetch", "64"]


def _cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` [s] (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _throughput(n_workers: int, n_jobs: int, repeats: int, standalone: bool, cpu: dict | None = None) -> list[float]:
    """jobs/s of ``repeats`` maps of ``n_jobs`` no-op jobs through a broker and ``n_workers``.

    With a standalone broker, ``cpu`` receives the CPU time per job [s] of broker, workers, client.
    """
    broker_proc = None
    if standalone:
        ports = []
        for _ in range(2):
            with socket.socket() as s:
                s.bind(("127.0.0.1", 0))
                ports.append(s.getsockname()[1])
        front, back = (f"tcp://127.0.0.1:{p}" for p in ports)
        broker_proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "femdem_protocol.broker",
                "--frontend",
                front,
                "--backend",
                back,
                "--insecure",
            ],  # loopback only
            stderr=subprocess.DEVNULL,
        )
        broker = None
    else:
        broker = Broker().start()
        front, back = broker.frontend_url, broker.backend_url
    rates = []
    try:
        with LocalPool(n_workers, back, None, worker_args=WORKER_ARGS) as pool, BrokerClient(front) as client:
            _wait_workers(client, broker, n_workers)
            for _ in range(repeats):
                jobs = [Job(kind="noop") for _ in range(n_jobs)]
                if broker_proc is not None:
                    c0 = (_cpu_s(broker_proc.pid), sum(_cpu_s(p) for p in pool.pids()), time.process_time())
                t0 = time.perf_counter()
                client.map(jobs)
                rates.append(n_jobs / (time.perf_counter() - t0))
                if broker_proc is not None and cpu is not None:
                    c1 = (_cpu_s(broker_proc.pid), sum(_cpu_s(p) for p in pool.pids()), time.process_time())
                    for name, a, b in zip(("broker", "workers", "client"), c0, c1):
                        cpu.setdefault(name, []).append((b - a) / n_jobs)
    finally:
        if broker is not None:
            broker.stop()
        if broker_proc is not None:
            broker_proc.terminate()
            broker_proc.wait(10)
    return rates


def _wait_workers(client: BrokerClient, broker: Broker | None, n: int, timeout_s: float = 60.0) -> None:
    if broker is not None:
        broker.wait_for_workers(n, timeout_s)
        return
    deadline = time.monotonic() + timeout_s  # standalone broker: wait until n workers answered
    seen: set[str] = set()
    while len(seen) < n:
        if time.monotonic() > deadline:
            raise TimeoutError(f"only {len(seen)} of {n} workers answered")
        for r in client.map([Job(kind="noop", params={"sleep_s": 0.05}) for _ in range(2 * n)]):
            seen.add(r.worker)


def _codec_s(repeats: int = 2000) -> float:
    """Encode + decode of one job and one result (the wire work per job, one side) [s]."""
    job = Job(
        id="b:1",
        kind="dem",
        run="r",
        gp=1,
        step=1,
        snapshot_key="k" * 40,
        trial_key="t" * 40,
        params={"dt": 1e-6, "n": 10},
        dF=np.eye(2)[None] * 1e-3,
    )
    res = Result(id="b:1", P=np.eye(2)[None], trial_key="t" * 40, info={"steps": 100})
    t0 = time.perf_counter()
    for _ in range(repeats):
        decode(encode(job))
        decode(encode(res))
    return (time.perf_counter() - t0) / repeats


def _store_io_s(url: str, repeats: int) -> float:
    """get + put of a 50 kB snapshot (put of a new key, as a worker does) [s], median."""
    store = open_store(url)
    blob = os.urandom(SNAPSHOT_BYTES)
    store.put("femdem:bench:gp:0:step:0:init", blob)
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        data = store.get("femdem:bench:gp:0:step:0:init")
        store.put(f"femdem:bench:gp:0:step:1:it{i}.base", data)
        times.append(time.perf_counter() - t0)
    store.delete_run("bench")
    store.close()
    return statistics.median(times)


def _job_latency_s(store_url: str, n_jobs: int) -> tuple[float, float]:
    """Median round trip of one job (client -> broker -> worker: store get + put of 50 kB ->
    broker -> client), jobs sent one at a time, and the median store time in the worker [s]."""
    store = open_store(store_url)
    store.put(K.snapshot_key("lat", 0, 0, "init"), os.urandom(SNAPSHOT_BYTES))
    times, store_times = [], []
    with Broker() as broker, LocalPool(1, broker.backend_url, store_url, worker_args=WORKER_ARGS):
        broker.wait_for_workers(1, 60)
        with BrokerClient(broker.frontend_url) as client:
            for i in range(n_jobs + 5):
                job = Job(
                    kind="noop",
                    run="lat",
                    gp=0,
                    step=1,
                    snapshot_key=K.snapshot_key("lat", 0, 0, "init"),
                    trial_key=K.snapshot_key("lat", 0, 1, f"it{i}.base"),
                    dF=np.eye(2)[None],
                )
                t0 = time.perf_counter()
                (r,) = client.map([job])
                if i >= 5:  # the first jobs warm up connections and caches
                    times.append(time.perf_counter() - t0)
                    store_times.append(r.info["store_s"])
    store.delete_run("lat")
    store.close()
    return statistics.median(times), statistics.median(store_times)


class _Redis:
    """A throw-away redis-server with AOF (appendfsync always is set by the store on 7.0)."""

    def __init__(self) -> None:
        self.dir = tempfile.mkdtemp(prefix="femdem-bench-redis-")
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.proc = subprocess.Popen(
            [
                "redis-server",
                "--port",
                str(self.port),
                "--bind",
                "127.0.0.1",
                "--save",
                "",
                "--appendonly",
                "yes",
                "--dir",
                self.dir,
            ],
            stdout=subprocess.DEVNULL,
        )
        import redis

        for _ in range(200):
            try:
                redis.Redis(port=self.port).ping()
                return
            except redis.ConnectionError:
                time.sleep(0.02)

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait()
        shutil.rmtree(self.dir, ignore_errors=True)


_BUSY = (
    "import time\nt=time.perf_counter(); c=time.process_time(); x=0\n"
    "for i in range(5_000_000): x+=i\nprint(time.process_time()-c, time.perf_counter()-t)"
)


def _free_cores(n: int = 2) -> float:
    """How many cores ``n`` CPU-bound processes actually get right now (sum CPU / wall), to read
    the speed-up against: on a host shared with other jobs it can be well below ``n``."""
    procs = [subprocess.Popen([sys.executable, "-c", _BUSY], stdout=subprocess.PIPE, text=True) for _ in range(n)]
    outs = [tuple(map(float, p.communicate()[0].split())) for p in procs]
    return sum(c for c, _ in outs) / max(w for _, w in outs)


def _dem_status() -> str | None:
    """None if the ``dem`` job kind can run here, else the reason it cannot."""
    try:
        from femdem_rve.worker.kinds import run_dem  # noqa: F401 - the dem kind and the DEM package

        return None
    except Exception as exc:  # JobKindUnavailable, ImportError
        return str(exc)


def default_scene():
    """A two-scale scene that sets only what has no default (mesh and supports): its material and
    DEM solver are the scene defaults (400 grains, relaxation to tolerance)."""
    from femdem_protocol.scene import parse_scene

    return parse_scene(
        {
            "kind": "two-scale",
            "name": "scene-defaults",
            "macro": {
                "mesh": {"type": "rectangle", "width": 0.05, "height": 0.1, "nx": 1, "ny": 1},
                "displacements": [{"face": "bottom", "uy": 0.0}, {"face": "top", "uy": -0.001}],
            },
        },
        source="bench: scene defaults",
    )


def _scene_file(name: str):
    from femdem_protocol.scene.loader import load_scene

    return load_scene(SCENES / name)


def _demo_scene(n_grains: int):
    scene = _scene_file("demo-two-scale.toml")
    return scene.model_copy(update={"material": scene.material.model_copy(update={"n_grains": n_grains})})


#: the full benchmark's second DEM case: the RVE job of the biaxial two-scale scene
SCENE_RVE_LABEL = "biaxial-two-scale-smooth RVE (0.2 % axial step: 1e-6 strain per DEM step + 500 fixed steps)"
_DF_BIAXIAL = np.array([[5e-4, 0.0], [0.0, -2e-3]])  # one 0.2 % step of the biaxial test


def _dem_rve(scene):
    """(params dict, snapshot bytes) of the scene's RVE prepared by ``prepare_from_scene``."""
    from femdem_rve.from_scene import params_from_scene, params_to_dict, prepare_from_scene
    from femdem_rve.snapshot import encode as encode_rve

    state, _ = prepare_from_scene(scene)
    return params_to_dict(params_from_scene(scene)), encode_rve(state)


_DF = np.array([[-2e-4, 5e-5], [5e-5, 1e-4]])  # a typical macro increment (0.02 % axial strain)


def _dem(r: Result) -> float:
    """DEM compute time of a job [s]: ``run_increment`` alone (``info["time_s"]``; a job of k runs:
    summed over its runs), without the snapshot decoding/encoding, store I/O and parameter handling
    around it in the worker."""
    return sum(_run_times(r))


def _run_times(r: Result) -> list[float]:
    """DEM compute time [s] of every RVE run of a job (its base run, then its ``runs``)."""
    return [float(r.info["time_s"])] + [float(x["time_s"]) for x in r.runs]


def _iteration_jobs(
    params: dict, key_of, trial_of, n_gp: int, trace: bool, dF: np.ndarray = _DF, n_workers: int | None = None
) -> list[Job]:
    """One Newton iteration's jobs as the service backend sends them: the RVE material's requests
    (per Gauss point a base run that stores its trial and 4 runs perturbed by ε = 2e-5, loaded in the
    base run's sub-steps), split by :func:`~femdem_macro.service.rve_backend.split_jobs` for
    ``n_workers`` workers (None: one 5-run job per point; 0: always split, 5 one-run jobs per
    point); ``dF`` is the base increment."""
    import dataclasses

    from femdem_macro.materials.rve import gauss_point_jobs
    from femdem_macro.service.rve_backend import split_jobs

    jobs = gauss_point_jobs(
        [key_of(g) for g in range(n_gp)],
        np.broadcast_to(dF, (n_gp, 2, 2)),
        run="dem",
        step=1,
        params=params,
        scheme="forward",
        epsilon=2e-5,
        trace=trace,
    )
    jobs = [dataclasses.replace(job, trial_key=trial_of(g)) for g, job in enumerate(jobs)]
    return split_jobs(jobs, n_workers)[0]


#: the worker-side stages of :func:`stage_ledger`, in job order
STAGES = ("head", "gap", "pre", "encode", "store", "post", "tail")


def stage_ledger(t_start: float, t_end: float, results: list[Result]) -> dict:
    """Split the wall time of one ``map`` through ONE single-threaded worker into DEM and overhead.

    ``results`` carry ``info["trace"]`` (``_trace`` jobs; ``time.perf_counter`` stamps, one clock
    for all processes of a host) and are sorted here by the time the worker dequeued them. The
    stages add up exactly: ``t_end - t_start = dem + head + gap + pre + encode + store + post + tail``
    with (all [s], summed over the jobs)

    * head: ``map`` called -> the worker starts the first job (client encoding, broker, transport);
    * gap: a job done -> the next one dequeued (result encoding and hand-off to the socket thread,
      waiting for the GIL or for the next job);
    * pre: dequeued -> DEM starts (kind dispatch, snapshot from the cache or store + decode, params);
    * dem: ``run_increment`` (the DEM compute);
    * encode: DEM done -> new snapshot encoded (base jobs; info dict for all);
    * store: snapshot ``put`` and info conversion;
    * post: the Result built;
    * tail: the last job done -> ``map`` returns (its result through broker and client).

    With the worker's writer thread (``--write-behind``) a base job's snapshot is encoded and stored
    after "done", beside the next job: ``write_behind`` sums those writes (not part of the wall
    time split; a write still running when the last job ends shows in ``tail``).
    """
    tr = sorted((r.info["trace"] for r in results), key=lambda t: t["dequeued"])
    out = dict.fromkeys(("dem", *STAGES), 0.0)
    out["head"] = tr[0]["dequeued"] - t_start
    out["tail"] = t_end - tr[-1]["done"]
    for prev, t in zip([None, *tr[:-1]], tr):
        if prev is not None:
            out["gap"] += t["dequeued"] - prev["done"]
        out["pre"] += t["loaded"] - t["dequeued"]
        out["dem"] += t["dem_end"] - t["loaded"]
        out["encode"] += t["encoded"] - t["dem_end"]
        out["store"] += t["stored"] - t["encoded"]
        out["post"] += t["done"] - t["stored"]
    out["write_behind"] = sum(t["write_end"] - t["write_start"] for t in tr if "write_end" in t)
    out["wall"] = t_end - t_start
    return out


def _dem_jobs_one_at_a_time(params: dict, snapshot: bytes, n_jobs: int, dF: np.ndarray = _DF) -> dict:
    """Per-job overhead of ``dem`` jobs sent one at a time to 1 worker (local store): round trip
    minus the worker's DEM time (``run_increment``), against the DEM time of the same job in-process."""
    from femdem_rve.from_scene import params_from_dict
    from femdem_rve.job import run_increment
    from femdem_rve.snapshot import decode as decode_rve

    tmp = tempfile.mkdtemp(prefix="femdem-bench-one-")
    url = f"local:{tmp}"
    store = open_store(url)
    key = K.snapshot_key("one", 0, 0, "init")
    store.put(key, snapshot)
    dp = params_from_dict(params)
    state = decode_rve(snapshot)
    inproc = [run_increment(state, dF, dp)[1].time_s for _ in range(max(5, n_jobs // 4))]
    trips, dems, stores = [], [], []
    with Broker() as broker, LocalPool(1, broker.backend_url, url, worker_args=["--prefetch", "1"]):
        broker.wait_for_workers(1, 300)
        with BrokerClient(broker.frontend_url) as client:
            for i in range(n_jobs + 5):
                job = Job(
                    kind="dem",
                    run="one",
                    gp=0,
                    step=1,
                    snapshot_key=key,
                    trial_key=K.snapshot_key("one", 0, 1, f"trial.{i:06d}"),
                    params=dict(params),
                    dF=dF[None],
                )
                t0 = time.perf_counter()
                (r,) = client.map([job])
                if i >= 5:
                    trips.append(time.perf_counter() - t0)
                    dems.append(_dem(r))
                    stores.append(r.info["store_s"])
    store.close()
    shutil.rmtree(tmp, ignore_errors=True)
    over = [a - b for a, b in zip(trips, dems)]
    return {
        "jobs": n_jobs,
        "round_trip_s_median": statistics.median(trips),
        "dem_s_in_worker_median": statistics.median(dems),
        "dem_s_in_process_median": statistics.median(inproc),
        "store_s_in_worker_median": statistics.median(stores),
        "overhead_s_median": statistics.median(over),
        "overhead_fraction_of_dem": statistics.median(over) / statistics.median(dems),
    }


#: variants of :func:`ab_overhead` in the benchmark: a Gauss point's 5 runs as one stacked ``dem``
#: job (``dF`` (5, 2, 2), the default) against 5 separate ``dem`` jobs (``n_workers`` 0: never grouped), same worker
AB_VARIANTS = {
    "gp_jobs": {"worker_args": ["--prefetch", "1"]},
    "separate_jobs": {"worker_args": ["--prefetch", "1"], "n_workers": 0},
}


def ab_overhead(
    params: dict, snapshot: bytes, n_gp: int, rounds: int, variants: dict[str, list[str] | dict] | None = None
) -> dict:
    """overhead_fraction of variants (name -> worker command-line arguments, or a map with
    ``worker_args``, ``client`` (:class:`BrokerClient` keyword arguments), ``env`` (the workers'
    extra environment), ``client_cls`` (instead of :class:`BrokerClient`) and ``n_workers`` (how
    :func:`_iteration_jobs` groups the runs; default None: one stacked job per Gauss point)) measured in
    one run: one broker and ONE worker per variant, all started at once; per round each variant
    maps one traced Newton iteration (:func:`_iteration_jobs`, ``n_gp`` Gauss points), the order
    alternating between rounds, so both see the same machine load. Returns per variant the median
    fraction, the per-round fractions and the stage fractions (medians), plus ``ratio`` = median
    over the rounds of fraction(first variant) / fraction(second variant)."""
    variants = dict(variants or AB_VARIANTS)
    names = list(variants)
    tmp = tempfile.mkdtemp(prefix="femdem-bench-ab-")
    url = f"local:{tmp}"
    store = open_store(url)
    for g in range(n_gp):
        store.put(K.snapshot_key("dem", g, 0, "init"), snapshot)
    fr: dict[str, list[float]] = {n: [] for n in names}
    led: dict[str, list[dict]] = {n: [] for n in names}
    walls: dict[str, list[float]] = {n: [] for n in names}
    dems: dict[str, list[float]] = {n: [] for n in names}
    stack = []
    try:
        clients = {}
        for n in names:
            broker = Broker().start()
            stack.append(broker)
            spec = variants[n] if isinstance(variants[n], dict) else {"worker_args": variants[n]}
            pool = LocalPool(
                1, broker.backend_url, url, worker_args=spec.get("worker_args", []), env=spec.get("env")
            ).start()
            stack.append(pool)
            broker.wait_for_workers(1, 300)
            clients[n] = spec.get("client_cls", BrokerClient)(broker.frontend_url, **spec.get("client", {}))
            stack.append(clients[n])
        for it in range(rounds + 1):  # round 0 warms caches
            order = names if it % 2 == 0 else names[::-1]
            for n in order:
                tag = K.trial_tag(1000 * (names.index(n) + 1) + it)
                spec = variants[n] if isinstance(variants[n], dict) else {}
                jobs = _iteration_jobs(
                    params,
                    lambda g: K.snapshot_key("dem", g, 0, "init"),
                    lambda g, tag=tag: K.snapshot_key("dem", g, 1, tag),
                    n_gp,
                    trace=True,
                    n_workers=spec.get("n_workers"),
                )
                t0 = time.perf_counter()
                results = clients[n].map(jobs)
                t1 = time.perf_counter()
                if it == 0:
                    continue
                dem = sum(_dem(r) for r in results)
                fr[n].append((t1 - t0 - dem) / dem)
                led[n].append(stage_ledger(t0, t1, results))
                walls[n].append(t1 - t0)
                dems[n].append(dem)
    finally:
        for obj in reversed(stack):
            (obj.stop if isinstance(obj, (Broker, LocalPool)) else obj.close)()
        store.close()
        shutil.rmtree(tmp, ignore_errors=True)
    med = statistics.median
    out: dict = {
        "variants": {
            n: v if isinstance(v, list) else {k: x for k, x in v.items() if k != "client_cls"}
            for n, v in variants.items()
        },
        "rounds": rounds,
        "jobs_per_iteration": 5 * n_gp,
    }
    for n in names:
        out[n] = {
            "overhead_fraction": med(fr[n]),
            "overhead_fractions": fr[n],
            "wall_s_median": med(walls[n]),
            "dem_s_median": med(dems[n]),
            "stages_fraction_of_dem": {k: med(L[k] / L["dem"] for L in led[n]) for k in (*STAGES, "write_behind")},
        }
    if len(names) >= 2:
        a, b = names[:2]
        out["ratio"] = med(x / y for x, y in zip(fr[a], fr[b]))
        out["ratio_of"] = f"{a} / {b}"
        # the same jobs: wall and DEM time compared directly (a cost moved into the DEM call,
        # e.g. a GIL wait, would show in dem_ratio)
        out["wall_ratio"] = med(x / y for x, y in zip(walls[a], walls[b]))
        out["dem_ratio"] = med(x / y for x, y in zip(dems[a], dems[b]))
    return out


def _dem_service(scene, label: str, n_gp: int, repeats: int, ab_rounds: int = 0, dF: np.ndarray = _DF) -> dict:
    """One Newton iteration's jobs (per Gauss point 1 base + 4 perturbed runs, as
    :func:`_iteration_jobs` groups them for the number of workers) through the
    service with 1 and 2 workers: wall time, DEM time, overhead fraction, its stage ledger and the
    speed-up (see ``dem_setup`` in :func:`run_service_bench`); ``ab_rounds`` > 0: also
    :func:`ab_overhead` of stacked jobs against 5 separate ``dem`` jobs per Gauss point."""
    params, snapshot = _dem_rve(scene)
    n_grains = scene.material.n_grains
    tmp = tempfile.mkdtemp(prefix="femdem-bench-dem-")
    url = f"local:{tmp}"
    store = open_store(url)
    for g in range(n_gp):
        store.put(K.snapshot_key("dem", g, 0, "init"), snapshot)
    n_jobs = 5 * n_gp  # RVE runs per iteration; "per job" below = per RVE run
    out: dict = {
        "scene": label,
        "relaxation": scene.solver.dem.relaxation,
        "n_grains": n_grains,
        "dF": dF.tolist(),
        "snapshot_bytes": len(snapshot),
        "gauss_points": n_gp,
        "jobs_per_iteration": n_jobs,
        "messages_per_iteration": {},
        "repeats": repeats,
    }
    walls: dict[int, list[float]] = {}
    out["load_average_before"] = os.getloadavg()
    out["free_cores_before"] = _free_cores()
    fractions, per_job, ledgers, cpu_fractions, dem_medians = [], [], [], [], []
    for n_workers in (1, 2):
        walls[n_workers] = []
        with Broker() as broker, LocalPool(n_workers, broker.backend_url, url, worker_args=["--prefetch", "1"]) as pool:
            broker.wait_for_workers(n_workers, 300)
            with BrokerClient(broker.frontend_url) as client:
                for it in range(repeats + 1):  # iteration 0 warms caches
                    tag = K.trial_tag(it + 100 * n_workers)
                    jobs = _iteration_jobs(
                        params,
                        lambda g: K.snapshot_key("dem", g, 0, "init"),
                        lambda g, tag=tag: K.snapshot_key("dem", g, 1, tag),
                        n_gp,
                        trace=True,
                        dF=dF,
                        n_workers=n_workers,
                    )
                    out["messages_per_iteration"][n_workers] = len(jobs)
                    c0 = sum(_cpu_s(pid) for pid in pool.pids()) + time.process_time()
                    t0 = time.perf_counter()
                    results = client.map(jobs)
                    t1 = time.perf_counter()
                    cpu = sum(_cpu_s(pid) for pid in pool.pids()) + time.process_time() - c0
                    if it == 0:
                        continue
                    walls[n_workers].append(t1 - t0)
                    if n_workers == 1:
                        dem = sum(_dem(r) for r in results)
                        dem_cpu = sum(r.info["dem_cpu_s"] for r in results)
                        fractions.append((t1 - t0 - dem) / dem)
                        per_job.append((t1 - t0 - dem) / n_jobs)
                        cpu_fractions.append((cpu - dem_cpu) / dem_cpu)
                        ledgers.append(stage_ledger(t0, t1, results))
                        dem_medians.append(statistics.median(t for r in results for t in _run_times(r)))
    store.close()
    shutil.rmtree(tmp, ignore_errors=True)
    med = statistics.median
    out["dem_s_per_job_median"] = med(dem_medians)
    out["overhead_fraction"] = med(fractions)
    out["overhead_fractions"] = fractions
    out["per_job_overhead_s"] = med(per_job)
    out["overhead_cpu_fraction_1_worker"] = med(cpu_fractions)
    out["overhead_cpu_fractions_1_worker"] = cpu_fractions
    out["stages_s_per_job_1_worker"] = {k: med(L[k] for L in ledgers) / n_jobs for k in ("dem", *STAGES)}
    out["stages_fraction_of_dem_1_worker"] = {k: med(L[k] / L["dem"] for L in ledgers) for k in STAGES}
    for n_workers, w in walls.items():
        sfx = f"{n_workers}_worker{'s' if n_workers > 1 else ''}"
        out[f"walls_s_{sfx}"] = w
        out[f"wall_s_{sfx}"] = med(w)
    out["speedup_2_workers"] = med(walls[1]) / med(walls[2])
    out["speedup_2_workers_best"] = min(walls[1]) / min(walls[2])
    out["one_at_a_time"] = _dem_jobs_one_at_a_time(params, snapshot, 20 if repeats <= 3 else 100, dF)
    if ab_rounds > 0:
        out["ab_gp_jobs"] = ab_overhead(params, snapshot, n_gp, ab_rounds)
    return out


def run_service_bench(quick: bool = False, out_dir: str | os.PathLike | None = None) -> dict:
    """Run the service benchmark and write ``service-<date>.json`` into ``out_dir`` (default ``out/bench``).

    Returns the result dictionary (see the module docstring).
    """
    out_dir = Path(out_dir or DEFAULT_OUT / "bench")
    out_dir.mkdir(parents=True, exist_ok=True)
    n_jobs, repeats, n_lat = (5000, 2, 50) if quick else (20000, 3, 300)
    bar = progress.current()  # phases: 4 throughput configurations, the overheads, the DEM runs
    if bar is not None:
        bar.set_total(4 + 1 + (1 if quick else 3))
    load0 = os.getloadavg()
    throughput = {}
    cpu: dict[str, list[float]] = {}
    for standalone in (False, True):
        mode = "standalone_broker_process" if standalone else "embedded_broker_thread"
        throughput[mode] = {}
        for n_workers in (1, 2):
            rates = _throughput(n_workers, n_jobs, repeats, standalone, cpu if n_workers == 1 else None)
            throughput[mode][f"{n_workers}_worker{'s' if n_workers > 1 else ''}"] = {
                "best": max(rates),
                "median": statistics.median(rates),
                "runs": rates,
            }
            progress.advance(info=f"throughput {mode}, {n_workers} worker(s)")
    best = max((v["best"], m, k) for m, d in throughput.items() for k, v in d.items())

    tmp = tempfile.mkdtemp(prefix="femdem-bench-store-")
    local_url = f"local:{tmp}"
    overhead = {
        "codec_job_and_result_s": _codec_s(),
        "store_get_put_50kB_local_s": _store_io_s(local_url, 20 if quick else 100),
    }
    per_job, in_worker = _job_latency_s(local_url, n_lat)
    overhead["store_in_worker_local_s"] = in_worker
    overhead["transport_and_dispatch_s"] = per_job - in_worker
    if shutil.which("redis-server"):
        rs = _Redis()
        try:
            overhead["store_get_put_50kB_redis_s"] = _store_io_s(rs.url, 20 if quick else 100)
            rt, in_worker = _job_latency_s(rs.url, n_lat)
            overhead["per_job_round_trip_redis_s"] = rt
            overhead["store_in_worker_redis_s"] = in_worker
        finally:
            rs.close()
    shutil.rmtree(tmp, ignore_errors=True)
    progress.advance(info="codec, store and per-job overheads")

    dem_reason = _dem_status()
    dem_runs = []
    if dem_reason is None:
        if not quick:
            dem_runs.append(_dem_service(_demo_scene(100), "demo-two-scale (fixed 200 relaxation steps)", 16, 5))
            progress.advance(info="DEM jobs, demo scene")
        main_dem = _dem_service(
            default_scene(), "scene defaults (400 grains, relaxation to tolerance)", 4 if quick else 16, 5, ab_rounds=10
        )
        dem_runs.append(main_dem)
        progress.advance(info="DEM jobs, scene defaults")
        if not quick:  # what the overhead is on the RVE job of a production scene
            dem_runs.append(
                _dem_service(_scene_file("biaxial-two-scale-smooth.toml"), SCENE_RVE_LABEL, 16, 3, dF=_DF_BIAXIAL)
            )
            progress.advance(info="DEM jobs, biaxial scene")
    else:
        main_dem = None
        progress.advance(1 if quick else 3, info=f"DEM skipped: {dem_reason}")
    scene_rve = next((r for r in dem_runs if r["scene"] == SCENE_RVE_LABEL), None)
    result = {
        "date": _dt.date.today().isoformat(),
        "quick": quick,
        "cpu_count": os.cpu_count(),
        "load_average_at_start": load0,
        "broker_jobs_per_s": best[0],
        "broker_jobs_per_s_config": f"{best[1]}, {best[2]}",
        "broker_goal_jobs_per_s": 10_000,
        "throughput": throughput,
        "cpu_s_per_job_1_worker": {k: statistics.median(v) for k, v in cpu.items()},
        "broker_cpu_bound_jobs_per_s": 1.0 / statistics.median(cpu["broker"]) if cpu.get("broker") else None,
        "throughput_setup": (
            f"{n_jobs} no-op jobs per map, client window 4096 / batch 64, worker "
            "credits 65 (1 thread + prefetch 64), all processes on this host"
        ),
        "per_job_overhead_s": per_job,
        "per_job_overhead_setup": (
            "median round trip of one job sent alone: client -> broker -> "
            "worker (local store get + put of 50 kB, not fsync-ed: only commits are) -> broker -> client"
        ),
        "overhead_breakdown": overhead,
        "overhead_fraction": main_dem["overhead_fraction"] if main_dem else None,
        "per_job_overhead_dem_s": main_dem["per_job_overhead_s"] if main_dem else None,
        "dem_s_per_job": main_dem["dem_s_per_job_median"] if main_dem else None,
        "overhead_stages_s_per_job": main_dem["stages_s_per_job_1_worker"] if main_dem else None,
        "overhead_fraction_one_job_at_a_time": (
            main_dem["one_at_a_time"]["overhead_fraction_of_dem"] if main_dem else None
        ),
        "overhead_cpu_fraction": main_dem.get("overhead_cpu_fraction_1_worker") if main_dem else None,
        "overhead_fraction_gp_jobs_over_separate_jobs": (
            main_dem["ab_gp_jobs"]["ratio"] if main_dem and "ab_gp_jobs" in main_dem else None
        ),
        "wall_gp_jobs_over_separate_jobs": (
            main_dem["ab_gp_jobs"]["wall_ratio"] if main_dem and "ab_gp_jobs" in main_dem else None
        ),
        "overhead_fraction_separate_jobs": (
            main_dem["ab_gp_jobs"]["separate_jobs"]["overhead_fraction"]
            if main_dem and "ab_gp_jobs" in main_dem
            else None
        ),
        "overhead_goal_fraction": 0.02,
        "scene_rve_overhead_fraction": scene_rve["overhead_fraction"] if scene_rve else None,
        "scene_rve_dem_s_per_job": scene_rve["dem_s_per_job_median"] if scene_rve else None,
        "speedup_2_workers": main_dem["speedup_2_workers"] if main_dem else None,
        "dem": dem_runs,
        "dem_setup": (
            "one Newton iteration as the service backend sends it: per Gauss point 1 base "
            "run (stores its trial) + 4 perturbed runs (loaded in the base run's sub-steps), "
            "stacked into one dem job per Gauss point (dF (5, 2, 2); split_jobs: at least 2 Gauss "
            "points per worker; messages_per_iteration), one map() call, local store, "
            "worker --prefetch 1; iteration 0 warms caches, then `repeats` iterations. "
            "DEM time = run_increment alone (info time_s, summed over a stacked job's runs): "
            "snapshot decode/encode, store I/O, parameters, messages and hand-offs are "
            "overhead. overhead_fraction = median over the iterations of (wall - sum of DEM "
            "time) / (sum of DEM time) with 1 worker (= per-run overhead / DEM time per RVE "
            "run); jobs_per_iteration and 'per job' count RVE runs (5 per Gauss point); "
            "per_job_overhead_s = (wall - sum DEM) / runs; stages_s_per_job_1_worker splits "
            "that wall time exactly "
            "(femdem_studies.bench.service.stage_ledger: head = map() call to first job started, gap = job "
            "done to next dequeued, pre = dequeued to DEM start, encode = snapshot encoding "
            "and, in a stacked job, the handling between its runs, "
            "store = put, post = Result built, tail = last job done to map() return), from "
            "perf_counter stamps of traced jobs (Job.trace) (one clock for the processes of this host), "
            "medians over the iterations per run; speedup_2_workers = median wall(1) / "
            "median wall(2) (best: min / min); the headline values are those of the "
            "scene-defaults RVE (400 grains, relaxation to tolerance); scene_rve_*: the "
            "same for the RVE job of scenes/biaxial-two-scale-smooth.toml (full run only); "
            "one_at_a_time: single dem jobs "
            "sent one at a time to 1 worker, overhead = round trip - DEM time in the worker, as a "
            "fraction of that DEM time; overhead_cpu_fraction = (CPU time of worker processes "
            "+ client/broker process - CPU time of the DEM calls) / CPU time of the DEM calls "
            "over one iteration with 1 worker, median of the repeats (/proc tick resolution "
            "10 ms); other jobs on this shared host make the wall-clock values vary between "
            "runs: free_cores_before says how many cores two busy processes got just before; "
            "ab_gp_jobs (ab_overhead): the same iteration alternately as stacked jobs and as "
            "5 separate dem jobs per Gauss point, one broker + 1 worker "
            "each, ratio / wall_ratio / dem_ratio = medians over the rounds of the two "
            "overhead fractions / walls / DEM times"
        ),
        "notes": [
            ("the dem job kind is not available: " + dem_reason) if dem_reason else "dem job kind measured end to end",
            "broker_jobs_per_s is wall-clock on a shared 2-core host where client, broker and "
            "workers compete for the cores (see load_average_at_start); "
            "broker_cpu_bound_jobs_per_s = 1 / (broker CPU time per job) is the rate one "
            "free core would sustain, not a measured rate.",
        ],
    }
    path = out_dir / f"service-{result['date']}.json"
    write_study_json(path, result)
    return result


def main(argv: list[str] | None = None) -> None:
    """Command line: ``python bench/service_bench.py [--quick] [--out DIR]``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--out", default=None)
    a = p.parse_args(argv)
    print(json.dumps(run_service_bench(a.quick, a.out), indent=1))
