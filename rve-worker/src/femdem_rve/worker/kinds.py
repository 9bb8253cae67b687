"""Registry of job kinds a worker can run.

A job kind is a function ``fn(job: Job, ctx: JobContext) -> Result`` (raise to fail the job; raise
:class:`RetryableJobError` to ask the broker for another attempt; with ``ctx.write_behind`` it may
return a :class:`Deferred` instead). The production registry holds:

* ``noop``: benchmark / test job. Creates the file ``params["started_file"]`` if given (a test
  knows the job is running), sleeps ``params["sleep_s"]`` [s] (``time.sleep``, releases the GIL),
  reads the snapshot at ``snapshot_key`` if given, writes it (or ``job.data``) to the trial key
  if given, and returns ``P = dF`` (echo; zeros without ``dF``), ``info["store_s"]`` (time spent in
  the store [s]) and ``data`` echoed when ``params["echo"]`` is true.
* ``dem``: the DEM runs of one Gauss point in one Newton iteration
  (:func:`femdem_rve.job.run_stack`): ``dF`` is the (k, 2, 2) stack of the job
  (``1 <= k <= DEM_GP_MAX_RUNS``), ``dF[0]`` the base increment (its snapshot goes to
  ``keys.attempt_key(trial_key, attempt)`` unless ``trial_key`` is None, ``job.tangent`` adds its
  contact-network tangent), ``dF[1:]`` the perturbed ones, loaded in ``dF[0]``'s sub-steps (or
  ``job.substeps_like``'s) and storing nothing, all from the same decoded snapshot at
  ``snapshot_key``; ``job.mode`` chooses relax / fixed; ``job.params`` is the plain dict of
  :class:`femdem_rve.params.DemParams` fields. ``P`` is (k, 2, 2) in the stack's order (a
  non-finite P fails the job), ``tangent`` the base run's, ``info`` the base run's diagnostics
  plus ``dem_s``, ``dem_cpu_s`` (CPU time of the DEM calls) and ``store_s`` [s], ``runs`` the
  perturbed runs' diagnostics. The results are those of k separate one-run jobs, bit for bit (the
  DEM is deterministic). Snapshots read are kept in an LRU cache per worker
  (:class:`JobCaches` of the :class:`JobContext`: :class:`SnapshotCache` of 64 MiB, the decoded
  states, the ``DemParams`` built per ``params`` dict): keys are immutable, so a cached value is
  always the stored one, and the runs of a Gauss point and the iterations of one step all read
  the same committed snapshot. ``job.trace`` (benchmarks) adds ``info["trace"]``:
  ``time.perf_counter()`` stamps [s] of the stages (recv, dequeued, start, loaded, dem_end,
  encoded, stored, done; prev_sent: when the worker last handed a result to its socket thread;
  write_start, write_end: the completion in the writer thread), comparable between processes of
  one host. In a service worker (``JobContext.write_behind``) a job with a ``trial_key`` returns a
  :class:`Deferred` right after the DEM call: the worker's writer thread checks P, encodes and
  stores the snapshot and builds the Result, which is sent only after the ``put`` returned, while
  the compute thread starts the next job.

Test-only kinds (e.g. one that kills the worker process) are never part of this registry: a test
passes module paths (``pkg.mod`` or ``/path/file.py``) whose ``KINDS`` mapping is merged in, via
``Worker(extra_kinds=...)``, ``--extra-kinds`` or the environment variable
``FEMDEM_WORKER_EXTRA_KINDS`` (comma separated).
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from femdem_protocol.keys import attempt_key
from femdem_protocol.messages import DEM_GP_MAX_RUNS, Job, Result
from femdem_protocol.plain import to_plain
from femdem_protocol.store import SnapshotStore

from ..from_scene import params_from_dict
from ..job import StackRun, run_stack
from ..snapshot import decode

__all__ = [
    "JobContext",
    "JobFn",
    "RetryableJobError",
    "JobKindUnavailable",
    "run_noop",
    "run_dem",
    "PRODUCTION_KINDS",
    "EXTRA_KINDS_ENV",
    "load_kinds",
    "plain",
    "SnapshotCache",
    "ParamsCache",
    "DecodedCache",
    "JobCaches",
    "Deferred",
]

EXTRA_KINDS_ENV = "FEMDEM_WORKER_EXTRA_KINDS"


class RetryableJobError(RuntimeError):
    """A transient failure (e.g. the store is unreachable): the broker may retry elsewhere."""


class JobKindUnavailable(RuntimeError):
    """The job kind cannot run on this worker (e.g. the DEM package is not installed)."""


@dataclass(frozen=True)
class JobContext:
    """What a job kind may use: the snapshot store, the worker name and the trial-key TTL [s].

    ``write_behind``: a kind may return a :class:`Deferred` instead of a :class:`Result` (the
    service worker completes it in its writer thread, beside the next job, and sends the result
    only then); False (a direct call): kinds return the finished :class:`Result`.
    """

    store: SnapshotStore | None
    worker: str = ""
    trial_ttl_s: float | None = 24 * 3600.0
    write_behind: bool = False
    #: called by a kind right before its compute call (the numba kernel, which releases the GIL):
    #: the worker then wakes its writer thread for the previous job, so that the wake-up does not
    #: compete for the GIL with this job's start (None: nothing to call)
    before_compute: Callable[[], None] | None = None
    #: ``cancelled(job_id)``: whether the job was cancelled while it runs (the broker's Cancel, or
    #: a stop whose grace period is over); a DEM kind asks it between batches of DEM steps and
    #: stops with ``StepsCancelled`` (None: never cancelled)
    cancelled: Callable[[str], bool] | None = None
    #: the worker's caches of snapshots, decoded states and parameters (one set per context: a
    #: worker builds its context once and keeps it)
    caches: JobCaches = field(default_factory=lambda: JobCaches())


@dataclass
class Deferred:
    """A computed job whose :class:`Result` is still to be completed: ``complete()`` does the rest
    (the checks of the outcome, the encoding and ``put`` of the trial snapshot, the result) and
    returns the result, which may be sent only then (the driver may commit the key it names); it
    raises as the kind itself would. ``trace``: the job's dict of trace stamps (``_trace`` jobs),
    which the caller may extend before ``complete()``; None: not traced."""

    complete: Callable[[], Result]
    trace: dict | None = None


JobFn = Callable[[Job, JobContext], "Result | Deferred"]


def plain(obj: Any) -> Any:
    """Convert ``obj`` to msgpack-able plain Python (numpy scalars/arrays -> numbers/lists, other
    objects -> ``str``); :func:`femdem_protocol.plain.to_plain`."""
    return to_plain(obj, unknown="str")


def _need_store(ctx: JobContext, job: Job) -> SnapshotStore:
    if ctx.store is None:
        raise JobKindUnavailable(f"job {job.id} ({job.kind}) needs a snapshot store; worker has none")
    return ctx.store


def _store_call(fn: Callable, *args: Any, **kw: Any) -> Any:
    """Run a store call; connection-type errors become :class:`RetryableJobError`."""
    try:
        return fn(*args, **kw)
    except (ConnectionError, TimeoutError, OSError) as exc:
        raise RetryableJobError(f"store unavailable: {type(exc).__name__}: {exc}") from exc
    except Exception as exc:
        if type(exc).__module__.startswith("redis") and "Connection" in type(exc).__name__:
            raise RetryableJobError(f"store unavailable: {exc}") from exc
        raise


def store_identity(store: SnapshotStore) -> str:
    """What tells stores apart in the worker's caches: the store's URL (or its object id)."""
    return getattr(store, "url", "") or f"object:{id(store)}"


class SnapshotCache:
    """Bounded LRU cache of immutable snapshots (bytes) by key; thread-safe.

    Parameters
    ----------
    max_bytes : total size kept [bytes]; the least recently used entries are dropped beyond it.
    """

    def __init__(self, max_bytes: int = 64 * 2**20) -> None:
        self.max_bytes = max_bytes
        self._data: OrderedDict[tuple[str, str], bytes] = OrderedDict()
        self._size = 0
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def get(self, store: SnapshotStore, key: str) -> bytes:
        """The snapshot under ``key``: from the cache, else from ``store`` (then cached).

        Entries are per store (its ``url``): keys are immutable within one store, not across stores.
        """
        ck = (store_identity(store), key)
        with self._lock:
            data = self._data.get(ck)
            if data is not None:
                self._data.move_to_end(ck)
                self.hits += 1
                return data
            self.misses += 1
        data = _store_call(store.get, key)
        with self._lock:
            if ck not in self._data and len(data) <= self.max_bytes:
                self._data[ck] = data
                self._size += len(data)
                while self._size > self.max_bytes:
                    _, old = self._data.popitem(last=False)
                    self._size -= len(old)
        return data


class _CountLru:
    """Thread-safe LRU of at most ``max_items`` values: :meth:`_lookup` and :meth:`_insert`."""

    def __init__(self, max_items: int):
        self.max_items = max_items
        self._data: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def _lookup(self, key):
        with self._lock:
            hit = self._data.get(key)
            if hit is not None:
                self._data.move_to_end(key)
            return hit

    def _insert(self, key, value) -> None:
        with self._lock:
            self._data[key] = value
            while len(self._data) > self.max_items:
                self._data.popitem(last=False)


class DecodedCache(_CountLru):
    """Small LRU of decoded RVE states by (store, immutable snapshot key); thread-safe.

    The 5 jobs of a Gauss point in one Newton iteration (base + 4 perturbed) start from the same
    committed snapshot: decoding it once saves a zlib inflate and an array copy per job. The DEM
    job never modifies its input state (it works on a copy).
    """

    def __init__(self, max_items: int = 64):
        super().__init__(max_items)

    def cached(self, key):
        """The decoded state under ``key`` if cached, else None."""
        return self._lookup(key)

    def get(self, key, blob: bytes):
        hit = self._lookup(key)
        if hit is not None:
            return hit
        state = decode(blob)
        self._insert(key, state)
        return state


class ParamsCache(_CountLru):
    """Small LRU of DEM parameter objects by the plain dict they were built from; thread-safe.

    Every job of a run carries the same parameters: building a ``DemParams`` and its digest (which
    the new snapshot records) costs ~0.1 ms per job, 1-2 % of a default job. The key keeps each
    value's type, so ``1``, ``1.0`` and ``True`` stay distinct; the cached object is frozen. The
    last hit is checked first by a dict comparison plus the values' types in key order (C-level,
    a few us instead of building the sorted key: the jobs of a run all carry the same dict).
    """

    def __init__(self, max_items: int = 16):
        super().__init__(max_items)
        self._last: tuple[dict, tuple, Any] | None = None

    def get(self, options: Mapping[str, Any], build: Callable[[dict], Any]):
        last = self._last
        if last is not None and options == last[0]:
            types = tuple(map(type, options.values()))
            if types == last[1] and tuple(options) == tuple(last[0]):
                return last[2]
        try:
            key = tuple(sorted((k, type(v).__name__, v) for k, v in options.items()))
            hash(key)
        except TypeError:  # an unhashable value (a list): no caching
            return build(dict(options))
        hit = self._lookup(key)
        if hit is None:
            hit = build(dict(options))
            digest = getattr(hit, "digest", None)
            if callable(digest):
                digest()  # computed once, kept by the frozen object
            self._insert(key, hit)
        snapshot = dict(options)  # a copy: the caller may change its dict later
        self._last = (snapshot, tuple(map(type, snapshot.values())), hit)
        return hit


@dataclass
class JobCaches:
    """The caches of one worker: raw snapshots (:class:`SnapshotCache`), decoded states
    (:class:`DecodedCache`) and DEM parameter objects (:class:`ParamsCache`)."""

    snapshots: SnapshotCache = field(default_factory=SnapshotCache)
    decoded: DecodedCache = field(default_factory=DecodedCache)
    params: ParamsCache = field(default_factory=ParamsCache)


def run_noop(job: Job, ctx: JobContext) -> Result:
    """Echo job for tests and benchmarks (see the module docstring)."""
    sleep_s = float(job.params.get("sleep_s", 0.0))
    started_file = job.params.get("started_file")
    if started_file:  # tests: tells another process that the job has started (before the sleep)
        with open(str(started_file), "a"):
            pass
    if sleep_s > 0:
        time.sleep(sleep_s)
    data = job.data
    t0 = time.perf_counter()
    if job.snapshot_key is not None:
        data = _store_call(_need_store(ctx, job).get, job.snapshot_key)
    written = None
    if job.trial_key is not None:
        written = attempt_key(job.trial_key, job.attempt)
        _store_call(_need_store(ctx, job).put, written, data or b"", ttl_s=ctx.trial_ttl_s)
    info = {"sleep_s": sleep_s, "store_s": time.perf_counter() - t0}
    P = job.dF if job.dF is not None else np.zeros((1, 2, 2))
    return Result(
        id=job.id,
        P=P,
        trial_key=written,
        info=info,
        worker=ctx.worker,
        attempt=job.attempt,
        data=job.data if job.params.get("echo") else None,
    )


def run_dem(job: Job, ctx: JobContext) -> Result | Deferred:
    """The DEM runs of ``job`` (see the module docstring). With ``ctx.write_behind`` a job that
    stores a trial snapshot runs its DEM calls here and returns a :class:`Deferred`: its
    ``complete()`` checks P, encodes and stores the snapshot and builds the result."""
    dF = job.dF
    if dF is None or dF.ndim != 3 or dF.shape[1:] != (2, 2) or not 1 <= dF.shape[0] <= DEM_GP_MAX_RUNS:
        shape = None if dF is None else tuple(dF.shape)
        raise ValueError(
            f"dem job {job.id}: field 'dF' must be a (k, 2, 2) array with "
            f"1 <= k <= {DEM_GP_MAX_RUNS}, got shape {shape}"
        )
    if job.snapshot_key is None:
        raise ValueError(f"{job.kind} job {job.id}: field 'snapshot_key' is required")
    store = _need_store(ctx, job)
    caches = ctx.caches
    trace = {"start": time.perf_counter()} if job.trace else None
    t0 = time.perf_counter()
    ck = (store_identity(store), job.snapshot_key)
    snapshot = caches.decoded.cached(ck)
    if snapshot is None:  # the raw bytes only when the decoded state is not cached
        snapshot = caches.decoded.get(ck, caches.snapshots.get(store, job.snapshot_key))
    store_s = time.perf_counter() - t0
    params = caches.params.get(job.params, params_from_dict)
    # only a job that stores a snapshot is completed behind: the put is worth the writer thread's
    # wake-up; for a perturbed job (~20 us of checks and result) the wake-up of a second thread
    # cost more than it saved on this loaded 2-core host (gap +45 us per job in A/B runs)
    deferred = ctx.write_behind and job.trial_key is not None
    snapshot_out = job.trial_key is not None and ("deferred" if deferred else True)
    if ctx.before_compute is not None:
        ctx.before_compute()
    stop = None if ctx.cancelled is None else partial(ctx.cancelled, job.id)
    t0, c0 = time.perf_counter(), time.thread_time()
    out = run_stack(
        snapshot,
        np.array(dF, dtype=np.float64),
        params,
        mode=job.mode,
        tangent=job.tangent,
        substeps_like=job.substeps_like,
        snapshot_out=snapshot_out,
        should_stop=stop,
    )
    dem_s, dem_cpu_s = time.perf_counter() - t0, time.thread_time() - c0
    if trace is not None:  # "dem" = the DEM calls alone; the rest of the loop counts as "encode"
        trace.update(loaded=t0, dem_end=t0 + out.dem_s, encoded=t0 + dem_s)
    finish = partial(_finish_dem, job, ctx, store, out, (dem_s, dem_cpu_s, store_s), trace, deferred)
    if deferred:
        if trace is not None:
            trace["stored"] = time.perf_counter()  # nothing is stored in this thread
        return Deferred(finish, trace)
    return finish()


def _finish_dem(
    job: Job,
    ctx: JobContext,
    store: SnapshotStore,
    out: StackRun,
    times: tuple[float, float, float],
    trace: dict | None,
    deferred: bool,
) -> Result:
    """The rest of :func:`run_dem` after the DEM calls: check P (finite, (k, 2, 2)), store the
    trial snapshot (``out.snapshot``: bytes, or a function returning them), build the Result."""
    t_start = time.perf_counter()
    dem_s, dem_cpu_s, store_s = times
    P = np.asarray(out.P, dtype=np.float64)
    if job.dF is None or P.shape != job.dF.shape or not all(map(math.isfinite, P.ravel().tolist())):
        raise ValueError(f"{job.kind} job {job.id}: run_stack returned a non-finite or mis-shaped P {P.tolist()}")
    written = None
    if job.trial_key is not None:  # perturbed (tangent) runs return P only
        written = attempt_key(job.trial_key, job.attempt)
        t0 = time.perf_counter()
        blob = out.snapshot() if callable(out.snapshot) else bytes(out.snapshot)
        _store_call(store.put, written, blob, ttl_s=ctx.trial_ttl_s)
        store_s += time.perf_counter() - t0
    info = plain(out.info)
    if trace is not None:
        if deferred:
            trace.update(write_start=t_start, write_end=time.perf_counter())
        else:
            trace["stored"] = time.perf_counter()
        info["trace"] = trace
    info.setdefault("time_s", dem_s)
    info["dem_s"] = dem_s
    info["dem_cpu_s"] = dem_cpu_s
    info["store_s"] = store_s
    return Result(
        id=job.id,
        P=P,
        tangent=out.tangent,
        trial_key=written,
        info=info,
        runs=plain(out.runs),
        worker=ctx.worker,
        attempt=job.attempt,
    )


PRODUCTION_KINDS: Mapping[str, JobFn] = {"noop": run_noop, "dem": run_dem}


def _import_kinds(spec: str) -> Mapping[str, JobFn]:
    if spec.endswith(".py") or os.sep in spec:
        path = Path(spec)
        mod_spec = importlib.util.spec_from_file_location(f"femdem_extra_kinds_{path.stem}", path)
        if mod_spec is None or mod_spec.loader is None:
            raise ImportError(f"cannot load job kinds from {spec!r}")
        module = importlib.util.module_from_spec(mod_spec)
        mod_spec.loader.exec_module(module)
    else:
        module = importlib.import_module(spec)
    kinds = getattr(module, "KINDS", None)
    if not isinstance(kinds, Mapping):
        raise ImportError(f"job-kind module {spec!r} has no KINDS mapping")
    return kinds


def load_kinds(extra: Iterable[str] = (), *, use_env: bool = True) -> dict[str, JobFn]:
    """The production kinds plus the ``KINDS`` of every extra module (and of the env variable)."""
    specs = list(extra)
    if use_env and os.environ.get(EXTRA_KINDS_ENV):
        specs += [s for s in os.environ[EXTRA_KINDS_ENV].split(",") if s.strip()]
    kinds = dict(PRODUCTION_KINDS)
    for spec in specs:
        kinds.update(_import_kinds(spec.strip()))
    return kinds
