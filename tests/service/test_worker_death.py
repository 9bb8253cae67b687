"""A worker that dies (of a signal: SIGABRT as from a corrupted heap) is not trusted (issue 20,
item 2): its running job counts toward the poison cap, and a result it sent but was not seen alive
after is dropped and its job re-run alone. The rule on the pure state machine, then on real worker
processes that abort."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from femdem_macro.service import BrokerClient, JobsFailed, LocalPool
from femdem_protocol.broker import Broker, BrokerConfig
from femdem_protocol.broker.state import (BrokerState, ClientSubmit, SendJob, SendToClient, Tick,
                                               WorkerReady, WorkerResult, WorkerSeen, handle)
from femdem_protocol.messages import Job

HB = 0.2
CRASH_KINDS = str(Path(__file__).with_name("crash_kinds.py"))
pytestmark = pytest.mark.timeout(90)


def _submit(s: BrokerState, job_id: str, now: float = 0.0) -> None:
    handle(s, ClientSubmit(now, b"c", job_id, [b"frames of " + job_id.encode()]))


def _sent(acts):
    return [(a.wid, a.job_id, a.attempt) for a in acts if isinstance(a, SendJob)]


def test_a_result_is_forwarded_only_once_its_worker_is_heard_again() -> None:
    s = BrokerState(config=BrokerConfig(heartbeat_s=1.0, liveness=3, max_attempts=3))
    handle(s, WorkerReady(0.0, b"w1", capacity=2, threads=1))
    _submit(s, "a")
    _submit(s, "b")
    _, acts = handle(s, WorkerResult(0.5, b"w1", "a", 0, [b"P of a"]))
    assert not [x for x in acts if isinstance(x, SendToClient)]
    _, acts = handle(s, WorkerSeen(0.501, b"w1"))  # the heartbeat right after: w1 lives on
    assert [x.frames for x in acts if isinstance(x, SendToClient)] == [[b"P of a"]]
    assert s.stats["done"] == 1 and "a" not in s.jobs


def test_a_worker_dying_after_a_result_is_not_trusted_with_it() -> None:
    s = BrokerState(config=BrokerConfig(heartbeat_s=1.0, liveness=3, max_attempts=3))
    handle(s, WorkerReady(0.0, b"w1", capacity=2, threads=1))
    _submit(s, "a")
    _submit(s, "b")
    handle(s, WorkerResult(0.5, b"w1", "a", 0, [b"P of a, from a damaged heap?"]))
    # w1 dies (SIGABRT) before any other word: silent past its expiry
    handle(s, WorkerReady(3.2, b"w2", capacity=2, threads=1))
    _, acts = handle(s, Tick(3.6))
    assert not [x for x in acts if isinstance(x, SendToClient)]
    assert s.stats["results_distrusted"] == 1 and s.stats["workers_expired"] == 1
    assert s.jobs["a"].losses == 0 and s.jobs["a"].suspect          # re-run alone, not blamed
    assert s.jobs["b"].losses == 1                                   # the running job: a loss
    assert _sent(acts) == [(b"w2", "a", 1)]                          # suspects run one at a time
    _, acts = handle(s, WorkerResult(4.0, b"w2", "a", 1, [b"P of a"]))
    assert _sent(acts) == [(b"w2", "b", 1)]
    _, acts = handle(s, WorkerResult(4.5, b"w2", "b", 1, [b"P of b"]))
    assert [x.frames for x in acts if isinstance(x, SendToClient)] == [[b"P of a"]]
    _, acts = handle(s, WorkerSeen(4.6, b"w2"))
    assert [x.frames for x in acts if isinstance(x, SendToClient)] == [[b"P of b"]]


def test_a_job_that_aborts_its_worker_is_failed_as_poison_after_max_attempts() -> None:
    cfg = BrokerConfig(heartbeat_s=HB, liveness=3, max_attempts=3)
    env = {"FEMDEM_WORKER_EXTRA_KINDS": CRASH_KINDS}
    args = ["--heartbeat-s", str(HB), "--no-warmup"]
    with Broker(config=cfg) as broker, \
            LocalPool(2, broker.backend_url, None, worker_args=args, env=env, respawn=True) as pool:
        broker.wait_for_workers(2)
        jobs = [Job(kind="noop", run="r", params={"sleep_s": 0.02}, dF=np.full((1, 2, 2), float(i))) for i in range(4)]
        jobs.insert(1, Job(kind="abort", run="r"))
        with BrokerClient(broker.frontend_url) as client:
            with pytest.raises(JobsFailed) as info:
                client.map(jobs, timeout_s=60)
        assert list(info.value.failures) == [1]
        failure = info.value.failures[1]
        assert failure.code == "poison" and failure.attempts in (3, 4), failure
        good = [r for i, r in enumerate(info.value.results) if i != 1]
        assert [r.P[0, 0, 0] for r in good] == [0, 1, 2, 3]
        deadline = time.monotonic() + 30  # the pool respawns each worker that died of SIGABRT
        while pool.restarts < failure.attempts and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pool.restarts == failure.attempts  # one death per attempt, no crash loop
