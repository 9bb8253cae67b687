"""The broker state machine, without a network: every rule of femdem_protocol.broker.state's docstring."""
from __future__ import annotations

from femdem_protocol.broker.state import (BrokerConfig, BrokerState, ClientCancel, ClientSeen,
                                               ClientSubmit,
                                               PeerUnreachable, SendJob, SendToClient, SendToWorker,
                                               Tick, WorkerDisconnect, WorkerReady, WorkerRejected,
                                               WorkerResult, WorkerSeen, handle)
from femdem_protocol.messages import Cancel, Disconnect, Failure, Heartbeat

CFG = BrokerConfig(heartbeat_s=1.0, liveness=3, max_attempts=3)


def new_state():
    return BrokerState(config=CFG)


def submit(state, job_id, now=0.0, client=b"c", run="r", timeout_s=60.0):
    return handle(state, ClientSubmit(now, client, job_id, [job_id.encode()], run=run, timeout_s=timeout_s))[1]


def sent_jobs(actions):
    return [(a.wid, a.job_id, a.attempt) for a in actions if isinstance(a, SendJob)]


def failures(actions):
    return [a.message for a in actions if isinstance(a, SendToClient) and isinstance(a.message, Failure)]


def test_queue_until_worker_then_dispatch_with_credits():
    s = new_state()
    assert submit(s, "j1") == [] and submit(s, "j2") == [] and submit(s, "j3") == []
    _, acts = handle(s, WorkerReady(0.0, b"w1", capacity=2))
    assert sent_jobs(acts) == [(b"w1", "j1", 0), (b"w1", "j2", 0)]
    _, acts = handle(s, WorkerResult(0.1, b"w1", "j1", 0, [b"result"]))
    assert not [a for a in acts if isinstance(a, SendToClient)]  # held until w1 is heard again
    assert sent_jobs(acts) == [(b"w1", "j3", 0)]                  # but its credit is free at once
    _, acts = handle(s, WorkerSeen(0.101, b"w1"))
    assert [a.frames for a in acts if isinstance(a, SendToClient)] == [[b"result"]]
    assert s.stats["done"] == 1


def test_worker_rejecting_a_job_fails_it_at_once_and_frees_its_credit():
    s = new_state()
    submit(s, "j1")
    submit(s, "j2")
    _, acts = handle(s, WorkerReady(0.0, b"w1", capacity=1))
    assert sent_jobs(acts) == [(b"w1", "j1", 0)]
    _, acts = handle(s, WorkerRejected(0.1, b"w1", "j1", "malformed", "job: field 'gp' must be int"))
    (f,) = failures(acts)
    assert f.id == "j1" and f.code == "malformed" and "'gp'" in f.error and not f.retryable
    assert sent_jobs(acts) == [(b"w1", "j2", 0)]  # not retried; the credit went to the next job
    assert s.stats["failed_malformed"] == 1
    # an error about anything else (unknown id, a job on another worker) only proves liveness
    _, acts = handle(s, WorkerRejected(5.0, b"w1", "nope", "malformed", "heartbeat unreadable"))
    assert acts == [] and "j2" in s.jobs
    _, acts = handle(s, Tick(6.5))  # 1.5 s after the error: w1 is not declared dead (liveness 3 s)
    assert b"w1" in s.workers and "j2" in s.jobs


def test_round_robin_between_workers():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1", capacity=2))
    handle(s, WorkerReady(0.0, b"w2", capacity=2))
    acts = []
    for i in range(4):
        acts += submit(s, f"j{i}")
    assert sorted(w for w, _, _ in sent_jobs(acts)) == [b"w1", b"w1", b"w2", b"w2"]


def test_dead_worker_jobs_redispatched_and_late_duplicate_dropped():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1"))
    submit(s, "j1")
    handle(s, WorkerReady(0.5, b"w2"))
    handle(s, WorkerSeen(2.9, b"w2"))
    _, acts = handle(s, Tick(3.1))  # w1 silent for > 3 s
    assert sent_jobs(acts) == [(b"w2", "j1", 1)]
    assert b"w1" not in s.workers and s.stats["workers_expired"] == 1
    _, acts = handle(s, WorkerResult(3.2, b"w1", "j1", 0, [b"late"]))  # the dead worker answers
    assert not [a for a in acts if isinstance(a, SendToClient)]
    assert any(isinstance(a, SendToWorker) and isinstance(a.message, Disconnect) for a in acts)
    assert s.stats["duplicates_dropped"] == 1
    handle(s, WorkerResult(3.3, b"w2", "j1", 1, [b"ok"]))
    _, acts = handle(s, WorkerResult(3.4, b"w2", "j1", 1, [b"ok again"]))  # a second copy
    assert [a.frames for a in acts if isinstance(a, SendToClient)] == [[b"ok"]]  # the first, trusted now
    assert s.stats["duplicates_dropped"] == 2


def test_poison_job_failed_after_max_attempts_prefetched_jobs_unpenalised():
    s = new_state()
    submit(s, "poison")
    submit(s, "innocent")
    now, kills, fails, n = 0.0, 0, [], 0
    while not fails and n < 10:
        wid = f"w{n}".encode()
        n += 1
        handle(s, WorkerReady(now, wid, capacity=2, threads=1))
        w = s.workers[wid]
        if "poison" in w.inflight:  # the worker dies while computing 'poison'
            now += 10.0
            for other in list(s.workers):
                if other != wid:
                    handle(s, WorkerSeen(now - 0.5, other))
            _, acts = handle(s, Tick(now))
            kills += 1
            fails = failures(acts)
    assert kills == 3 and [f.id for f in fails] == ["poison"] and fails[0].code == "poison"
    assert "poison" not in s.jobs
    assert s.jobs["innocent"].losses == 0  # it was only prefetched behind the poison job
    assert s.jobs["innocent"].worker is not None  # and runs (alone) on a live worker


def test_suspects_run_alone_so_a_misattributed_death_is_corrected():
    """The dead worker's result for 'x' never arrived, so 'x' is blamed instead of 'poison'; both
    become suspects and run alone, and the next death is blamed on the right job."""
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1", capacity=3, threads=1))
    for j in ("x", "poison", "y"):
        submit(s, j)
    _, acts = handle(s, Tick(10.0))  # w1 died while running 'poison' (x's answer was lost)
    assert s.jobs["x"].losses == 1 and s.jobs["poison"].losses == 0
    assert all(s.jobs[j].suspect for j in ("x", "poison", "y"))
    _, acts = handle(s, WorkerReady(10.0, b"w2", capacity=3))
    assert sent_jobs(acts) == [(b"w2", "x", 1)]  # alone, although w2 has 3 credits
    _, acts = handle(s, WorkerReady(10.0, b"w3", capacity=3))
    assert sent_jobs(acts) == [(b"w3", "poison", 1)]
    submit(s, "fresh", now=10.0)
    assert s.jobs["fresh"].worker is None  # both workers are exclusive
    _, acts = handle(s, WorkerResult(10.1, b"w2", "x", 1, [b"rx"]))
    assert sent_jobs(acts) == [(b"w2", "y", 1)]  # next suspect, again alone
    handle(s, WorkerSeen(12.0, b"w2"))
    _, acts = handle(s, Tick(13.5))  # w3 dies with only 'poison' on it
    assert s.jobs["poison"].losses == 1 and s.stats["dispatched_alone"] == 3


def test_job_timeout_redispatch_then_fail():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1"))
    submit(s, "slow", timeout_s=2.0)
    t, acts = 0.0, []
    for _ in range(3):
        t += 2.5
        handle(s, WorkerSeen(t - 0.1, b"w1"))
        _, acts = handle(s, Tick(t))
        assert any(isinstance(a, SendToWorker) and isinstance(a.message, Cancel) for a in acts)
        handle(s, WorkerReady(t, b"w1"))  # its lease expired: it was told to register again
    assert [f.code for f in failures(acts)] == ["timeout"]
    assert s.stats["timeouts"] == 3


def test_retryable_failure_is_retried_non_retryable_forwarded():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1"))
    submit(s, "j")
    _, acts = handle(s, WorkerResult(0.1, b"w1", "j", 0, [b"f"], ok=False, retryable=True))
    assert sent_jobs(acts) == [(b"w1", "j", 1)]
    _, acts = handle(s, WorkerResult(0.2, b"w1", "j", 1, [b"fail"], ok=False))
    assert [a.frames for a in acts if isinstance(a, SendToClient)] == [[b"fail"]]
    assert "j" not in s.jobs


def test_handback_redispatches_at_once_and_draining_worker_gets_nothing():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1", capacity=2))
    submit(s, "a")
    submit(s, "b")
    _, acts = handle(s, WorkerDisconnect(0.1, b"w1", handback=("b",), final=False))
    assert sent_jobs(acts) == []  # w1 is draining, no one else yet
    _, acts = handle(s, WorkerReady(0.2, b"w2", capacity=2))
    assert sent_jobs(acts) == [(b"w2", "b", 1)]
    assert s.jobs["b"].losses == 0
    handle(s, WorkerResult(0.3, b"w1", "a", 0, [b"ra"]))
    _, acts = handle(s, WorkerDisconnect(0.4, b"w1", final=True))  # a goodbye: w1 was alive after it
    assert [a.frames for a in acts if isinstance(a, SendToClient)] == [[b"ra"]]
    assert b"w1" not in s.workers


def test_cancel_run():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1"))
    submit(s, "a", run="r1")
    submit(s, "b", run="r1")
    submit(s, "c", run="r2")
    _, acts = handle(s, ClientCancel(0.1, b"other", run="r1"))
    assert sorted(f.id for f in failures(acts)) == ["a", "b"]
    assert all(f.code == "cancelled" for f in failures(acts))
    assert [a.message.jobs for a in acts if isinstance(a, SendToWorker)] == [["a"]]
    assert sent_jobs(acts) == [(b"w1", "c", 0)]  # the freed credit goes to the next job
    assert set(s.jobs) == {"c"}


def test_duplicate_submission_refused():
    s = new_state()
    submit(s, "a")
    acts = submit(s, "a")
    assert [a.message.code for a in acts if isinstance(a, SendToClient)] == ["duplicate"]


def test_heartbeats_sent_to_idle_workers_and_unknown_worker_told_to_register():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1"))
    _, acts = handle(s, Tick(1.0))
    assert [type(a.message) for a in acts if isinstance(a, SendToWorker)] == [Heartbeat]
    _, acts = handle(s, WorkerSeen(1.1, b"ghost"))
    assert isinstance(acts[0].message, Disconnect)


def test_full_queue_requeues_without_penalty_gone_worker_loses_running_job():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1"))
    submit(s, "a")
    _, acts = handle(s, PeerUnreachable(0.1, b"w1", True, "a", gone=False))
    assert s.jobs["a"].losses == 0 and b"w1" in s.workers
    assert sent_jobs(acts) == []  # congested until it is heard from again
    _, acts = handle(s, WorkerSeen(0.15, b"w1"))
    assert sent_jobs(acts) == [(b"w1", "a", 1)]
    handle(s, PeerUnreachable(0.2, b"w1", True, None, gone=True))
    assert s.jobs["a"].losses == 1 and not s.workers and list(s.suspects) == ["a"]


def test_silent_client_jobs_cancelled_pinging_client_kept():
    cfg = BrokerConfig(heartbeat_s=1.0, client_timeout_s=5.0)
    s = BrokerState(config=cfg)
    handle(s, WorkerReady(0.0, b"w1"))
    handle(s, ClientSubmit(0.0, b"gone", "g1", [b"g1"]))
    handle(s, ClientSubmit(0.0, b"gone", "g2", [b"g2"]))
    handle(s, ClientSubmit(0.0, b"alive", "a1", [b"a1"]))
    for t in range(1, 7):
        handle(s, ClientSeen(float(t), b"alive"))
        handle(s, WorkerSeen(float(t), b"w1"))
        _, acts = handle(s, Tick(float(t) + 0.5))
        if s.stats["clients_expired"]:
            break
    assert set(s.jobs) == {"a1"} and s.stats["cancelled_for_lost_client"] == 2
    assert [a.message.jobs for a in acts if isinstance(a, SendToWorker) and isinstance(a.message, Cancel)] == [["g1"]]
    assert sent_jobs(acts) == [(b"w1", "a1", 0)]


def test_job_latency_histogram_counts_submit_to_result_time():
    s = new_state()
    handle(s, WorkerReady(0.0, b"w1", capacity=2))
    submit(s, "j1", now=1.0)
    submit(s, "j2", now=1.0)
    handle(s, WorkerResult(1.004, b"w1", "j1", 0, [b"r"]))            # 4 ms
    handle(s, WorkerResult(3.0, b"w1", "j2", 0, [b"r"]))              # 2 s
    handle(s, WorkerSeen(3.1, b"w1"))                                  # released (timed at receipt)
    lat = s.latency
    assert lat["count"] == 2 and abs(lat["sum"] - 2.004) < 1e-12
    assert lat["buckets"][0.001] == 0 and lat["buckets"][0.01] == 1  # cumulative, as in Prometheus
    assert lat["buckets"][1.0] == 1 and lat["buckets"][5.0] == 2 and lat["buckets"][600.0] == 2
    handle(s, WorkerResult(3.5, b"w1", "j2", 0, [b"dup"]))            # a duplicate is not counted
    assert s.latency["count"] == 2
