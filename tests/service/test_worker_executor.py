"""The worker's job executor without a broker: its threads, queue and pipes (inproc ZeroMQ only)."""
from __future__ import annotations

import threading
import time

import numpy as np
import zmq

from femdem_protocol.messages import Failure, Job, Result
from femdem_protocol.wire import decode_many
from femdem_rve.worker import JobExecutor, WorkerConfig
from femdem_rve.worker.kinds import load_kinds


def _executor(kinds=None, **cfg) -> tuple[JobExecutor, zmq.Poller, list[zmq.Socket]]:
    config = WorkerConfig("tcp://unused", **cfg)
    ex = JobExecutor(config, kinds or load_kinds(use_env=False), None, "w", zmq.Context.instance())
    poller = zmq.Poller()
    return ex, poller, ex.start(poller)


def _collect(ex: JobExecutor, poller: zmq.Poller, pipes, n: int, timeout_s: float = 20.0):
    """Answers (id -> message) and dropped ids until ``n`` jobs are reported."""
    answers, dropped = {}, []
    deadline = time.monotonic() + timeout_s
    while len(answers) + len(dropped) < n and time.monotonic() < deadline:
        poller.poll(10)
        for job_id, msg in ex.take_pending():
            answers[job_id] = msg
        for pipe in pipes:
            got, gone = ex.read_pipe(pipe)
            for job_id, frames in got:
                ((msg, _),) = list(decode_many(frames))
                answers[job_id] = msg
            dropped += gone
    return answers, dropped


def test_jobs_are_answered_with_their_id_whether_piped_or_left_for_the_next_turn():
    ex, poller, pipes = _executor(threads=1, result_delay_s=0.005)
    try:
        for i in range(5):
            ex.enqueue(Job(id=f"j{i}", kind="noop", params={"sleep_s": 0.01}, dF=np.full((1, 2, 2), float(i))), 0)
        answers, dropped = _collect(ex, poller, pipes, 5)
        assert dropped == [] and sorted(answers) == [f"j{i}" for i in range(5)]
        assert all(isinstance(m, Result) and m.P[0, 0, 0] == float(m.id[1:]) for m in answers.values())
        assert ex.stats == {"jobs_done": 5, "jobs_failed": 0}
        deadline = time.monotonic() + 10  # the last job's bookkeeping ends right after its hand-over
        while ex.running and time.monotonic() < deadline:
            time.sleep(0.001)
        assert ex.running == frozenset()
    finally:
        ex.stop()


def test_cancel_and_an_old_generation_drop_queued_jobs_and_stop_a_running_one():
    started = threading.Event()

    def slow(job, ctx):  # runs until cancelled (what a DEM loop asks between batches of steps)
        started.set()
        while not ctx.cancelled(job.id):
            time.sleep(0.005)
        raise RuntimeError("cancelled")

    kinds = {**load_kinds(use_env=False), "slow": slow}
    ex, poller, pipes = _executor(kinds, threads=1)
    try:
        ex.enqueue(Job(id="run", kind="slow"), 0)
        assert started.wait(10) and ex.running == frozenset({"run"})
        ex.enqueue(Job(id="queued", kind="noop", params={"sleep_s": 0.01}), 0)
        ex.enqueue(Job(id="stale", kind="noop", params={"sleep_s": 0.01}), 0)
        ex.cancel(("run", "queued"))
        assert ex.take_queued(generation=1) == ["queued", "stale"]  # off the queue, reported by id
        ex.enqueue(Job(id="old", kind="noop", params={"sleep_s": 0.01}), 0)  # enqueued under generation 0
        ex.enqueue(Job(id="new", kind="noop", params={"sleep_s": 0.01}), 1)
        answers, dropped = _collect(ex, poller, pipes, 3)
        assert dropped == ["old"] and sorted(answers) == ["new", "run"]
        assert isinstance(answers["run"], Failure) and "cancelled" in answers["run"].error
        assert ex.stats["jobs_failed"] == 1
    finally:
        ex.stop()


def test_abort_all_stops_every_running_job():
    running = threading.Barrier(3)

    def slow(job, ctx):
        running.wait(10)
        while not ctx.cancelled(job.id):
            time.sleep(0.005)
        raise RuntimeError("aborted")

    ex, poller, pipes = _executor({"slow": slow}, threads=2)
    try:
        ex.enqueue(Job(id="a", kind="slow"), 0)
        ex.enqueue(Job(id="b", kind="slow"), 0)
        running.wait(10)
        ex.abort_all()
        answers, _ = _collect(ex, poller, pipes, 2)
        assert sorted(answers) == ["a", "b"] and all(isinstance(m, Failure) for m in answers.values())
    finally:
        ex.stop()


def test_an_instant_job_runs_in_the_calling_thread():
    ex = JobExecutor(WorkerConfig("tcp://unused"), load_kinds(use_env=False), None, "w", zmq.Context.instance())
    msg = ex.run_inline(Job(id="i", kind="noop", dF=np.full((1, 2, 2), 4.0)))
    assert isinstance(msg, Result) and msg.P[0, 0, 0] == 4.0 and msg.worker == "w"
    bad = ex.run_inline(Job(id="x", kind="noop", snapshot_key="k"))  # no store: a Failure, no raise
    assert isinstance(bad, Failure) and bad.id == "x"
