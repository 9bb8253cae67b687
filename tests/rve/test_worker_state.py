"""The worker's state machine, without a network: every rule of worker_state's docstring."""
from __future__ import annotations

import logging

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from femdem_protocol.messages import Cancel, Disconnect, Error, Failure, Heartbeat, Job, Ready, Result
from femdem_rve.worker.worker_state import (
    CHECK_AFTER_RESULTS_S,
    AbortAll,
    Answered,
    CancelJobs,
    Connect,
    Dropped,
    Enqueue,
    Exit,
    Log,
    Malformed,
    Phase,
    QueuedTaken,
    Received,
    RunInline,
    Send,
    SendFrames,
    Start,
    StopRequested,
    TakeQueued,
    Tick,
    TouchHealth,
    WorkerConfig,
    WorkerState,
    handle,
    poll_timeout_s,
)

HB = 1.0
CFG = WorkerConfig("tcp://broker:5556", heartbeat_s=HB, liveness=3, grace_s=10.0, reconnect_max_s=3.0,
                   threads=2, prefetch=1)
KINDS = ("dem", "noop")
DEM = Job(id="d1", kind="dem", snapshot_key="s", trial_key="t", dF=np.zeros((1, 2, 2)))


def started(config: WorkerConfig = CFG, now: float = 0.0) -> WorkerState:
    s = WorkerState(config, "w", KINDS, host="h", pid=7)
    handle(s, Start(now))
    return s


def sent(actions) -> list:
    return [a.message for a in actions if isinstance(a, Send)]


def job(job_id: str, kind: str = "dem", **kw) -> Job:
    return Job(id=job_id, kind=kind, snapshot_key="s", trial_key="t", dF=np.zeros((1, 2, 2)), **kw)


def test_start_connects_and_registers_with_its_credits():
    s = WorkerState(CFG, "w", KINDS, host="h", pid=7)
    _, acts = handle(s, Start(0.0))
    assert acts[0] == Connect("w/1")
    (ready,) = sent(acts)
    assert isinstance(ready, Ready) and (ready.capacity, ready.threads) == (3, 2)
    assert ready.kinds == ["dem", "noop"] and (ready.worker, ready.host, ready.pid) == ("w", "h", 7)
    assert s.phase is Phase.CONNECTED
    assert handle(s, Start(1.0))[1] == []  # a second Start changes nothing
    bare = WorkerState(WorkerConfig("tcp://b", threads=0, prefetch=-2), "w", KINDS)
    (ready,) = sent(handle(bare, Start(0.0))[1])
    assert (ready.capacity, ready.threads) == (1, 1)  # at least one thread, no negative prefetch


def test_health_file_touched_at_start_and_every_heartbeat_only_if_configured():
    s = started(WorkerConfig("tcp://b", heartbeat_s=HB, health_file="/tmp/alive"))
    _, acts = handle(s, Tick(0.5))
    assert not any(isinstance(a, TouchHealth) for a in acts)
    _, acts = handle(s, Tick(1.0))
    assert [a for a in acts if isinstance(a, TouchHealth)] == [TouchHealth()]
    s = WorkerState(CFG, "w", KINDS)
    _, acts = handle(s, Start(0.0))
    _, later = handle(s, Tick(5.0))
    assert not any(isinstance(a, TouchHealth) for a in acts + later)


def test_jobs_are_enqueued_run_inline_or_refused_by_kind():
    s = started()
    _, acts = handle(s, Received(0.1, DEM))
    assert acts == [Enqueue(DEM, 0)] and s.outstanding["d1"] == 1
    instant = Job(id="n1", kind="noop", dF=np.ones((1, 2, 2)))
    _, acts = handle(s, Received(0.1, instant))
    assert acts == [RunInline(instant)]
    sleepy = Job(id="n2", kind="noop", params={"sleep_s": 0.5})
    stored = Job(id="n3", kind="noop", trial_key="t")
    assert [type(handle(s, Received(0.1, j))[1][0]) for j in (sleepy, stored)] == [Enqueue, Enqueue]
    _, acts = handle(s, Received(0.1, Job(id="x", kind="nuke", attempt=2)))
    (f,) = sent(acts)
    assert isinstance(f, Failure) and (f.id, f.code, f.attempt, f.worker) == ("x", "unknown_kind", 2, "w")
    assert "'nuke'" in f.error and "['dem', 'noop']" in f.error
    assert "x" not in s.outstanding and s.stats["unknown_kind"] == 1


def test_answers_are_sent_then_a_heartbeat_proves_the_worker_lived_on():
    s = started()
    handle(s, Received(0.1, DEM))
    handle(s, Tick(0.1))
    frames = [b"header", b"P"]
    _, acts = handle(s, Answered(0.2, (("d1", frames),)))
    assert acts == [SendFrames(frames)] and not s.outstanding
    assert poll_timeout_s(s, 0.2, 0.004) == CHECK_AFTER_RESULTS_S
    assert handle(s, Tick(0.2))[1] == []          # the turn that sent the result
    assert sent(handle(s, Tick(0.201))[1]) == [Heartbeat()]  # the next turn: "still alive"
    assert handle(s, Tick(0.202))[1] == []
    # a message sent in the turn after the results is that word already: no extra heartbeat
    handle(s, Received(0.3, job("d2")))
    handle(s, Answered(0.4, (("d2", Result(id="d2")),)))
    handle(s, Tick(0.4))
    _, acts = handle(s, Received(0.401, Job(id="y", kind="nuke")))
    assert [type(m) for m in sent(acts)] == [Failure]
    assert sent(handle(s, Tick(0.401))[1]) == []


def test_heartbeats_both_ways():
    s = started()
    assert handle(s, Tick(0.9))[1] == []
    assert sent(handle(s, Tick(1.0))[1]) == [Heartbeat()]   # nothing sent for one interval
    assert sent(handle(s, Tick(1.5))[1]) == []
    for t in (2.5, 4.5, 6.5, 8.5):                           # the broker's heartbeats keep it alive
        handle(s, Received(t, Heartbeat()))
        _, acts = handle(s, Tick(t + 0.1))
        assert not any(isinstance(a, Connect) for a in acts)
    assert s.phase is Phase.CONNECTED and s.stats["reconnects"] == 0
    assert poll_timeout_s(s, 9.0, 0.004) == HB / 2          # idle: half a heartbeat


def test_broker_silence_reconnects_with_backoff_and_a_fresh_identity():
    s = started()
    _, acts = handle(s, Tick(3.0))
    assert not any(isinstance(a, TakeQueued) for a in acts)  # 3 s of silence is not more than 3 s
    _, acts = handle(s, Tick(3.1))
    assert TakeQueued("reconnect", 1) in acts and s.phase is Phase.BACKOFF
    assert any(isinstance(a, Log) and a.level == logging.WARNING and "silent" in a.text for a in acts)
    assert s.stats["reconnects"] == 1 and s.reconnect_at == pytest.approx(4.1)
    assert poll_timeout_s(s, 3.9, 0.004) == pytest.approx(0.2)
    assert handle(s, Tick(4.0))[1] == []  # backing off: no heartbeat into the old connection
    _, acts = handle(s, Tick(4.1))
    assert acts[0] == Connect("w/2") and isinstance(sent(acts)[0], Ready) and s.phase is Phase.CONNECTED
    # silent again: the backoff doubles, up to reconnect_max_s
    waits = []
    t = 4.1
    for _ in range(3):
        t += 3.1
        handle(s, Tick(t))
        waits.append(round(s.reconnect_at - t, 6))
        t = s.reconnect_at
        handle(s, Tick(t))
    assert waits == [2.0, 3.0, 3.0] and s.connections == 5
    # any word from the broker resets it
    handle(s, Received(t + 0.5, Heartbeat()))
    handle(s, Tick(t + 4.0))
    assert s.reconnect_at - (t + 4.0) == pytest.approx(HB)


def test_broker_vanishing_mid_job_drops_the_queue_and_sends_the_late_answer_after_the_new_ready():
    s = started()
    for j in ("run1", "run2", "queued"):
        handle(s, Received(0.1, job(j)))
    _, acts = handle(s, Tick(3.2))
    (take,) = [a for a in acts if isinstance(a, TakeQueued)]
    handle(s, QueuedTaken(3.2, ("queued",), take.purpose))  # the shell took the unstarted job
    assert sorted(s.outstanding) == ["run1", "run2"]
    # on the old connection meanwhile: ignored (the reconnection is decided)
    assert handle(s, Received(3.3, job("stale")))[1] == [] and "stale" not in s.outstanding
    assert handle(s, Malformed(3.3, "malformed", "junk"))[1] == [] and s.stats["ignored_in_backoff"] == 2
    assert handle(s, Answered(3.5, (("run1", [b"P1"]),)))[1] == []  # held
    _, acts = handle(s, Tick(4.2))
    assert acts[0] == Connect("w/2") and isinstance(acts[1], Send) and isinstance(acts[1].message, Ready)
    assert acts[2] == SendFrames([b"P1"]) and list(s.outstanding) == ["run2"]
    (enq,) = handle(s, Received(4.3, job("new")))[1]
    assert isinstance(enq, Enqueue) and enq.generation == 1  # jobs of the old connection would be dropped


def test_cancel_reaches_only_outstanding_jobs_and_drops_are_forgotten():
    s = started()
    handle(s, Received(0.1, job("a")))
    handle(s, Received(0.1, job("b")))
    _, acts = handle(s, Received(0.2, Cancel(jobs=["a", "b", "never-seen"])))
    assert acts == [CancelJobs(("a", "b"))]
    assert handle(s, Received(0.2, Cancel(jobs=["never-seen"])))[1] == []
    handle(s, Dropped(0.3, ("b",)))           # b was still queued: dropped unstarted
    handle(s, Answered(0.4, (("a", Failure(id="a", code="error", error="StepsCancelled")),)))
    assert not s.outstanding


def test_a_job_id_sent_twice_stays_outstanding_until_both_are_answered():
    s = started()
    handle(s, Received(0.1, job("a")))
    handle(s, Received(0.1, job("a")))
    handle(s, Answered(0.2, (("a", [b"1"]),)))
    assert s.outstanding["a"] == 1
    handle(s, Answered(0.3, (("a", [b"2"]),)))
    assert not s.outstanding
    handle(s, Answered(0.3, (("a", [b"3"]),)))  # an answer nobody waits for is still sent, no crash
    assert not s.outstanding


def test_broker_disconnect_drops_the_queue_and_registers_again():
    s = started()
    handle(s, Received(0.1, job("a")))
    _, acts = handle(s, Received(0.2, Disconnect(reason="unknown worker: register again")))
    assert acts[0].level == logging.INFO and TakeQueued("re-register", 1) in acts
    assert [type(m) for m in sent(acts)] == [Ready]
    handle(s, QueuedTaken(0.2, ("a",), "re-register"))
    assert not s.outstanding and s.connections == 1  # same socket, same identity


def test_lease_expiry_on_the_broker_cancels_running_jobs_and_re_registers():
    """The broker's answer to a hoarding worker: Cancel of its jobs, then Disconnect."""
    s = started()
    for j in ("r1", "r2", "q1"):
        handle(s, Received(0.1, job(j)))
    _, acts = handle(s, Received(60.0, Cancel(jobs=["r1", "r2", "q1"])))
    assert acts == [CancelJobs(("r1", "r2", "q1"))]
    _, acts = handle(s, Received(60.0, Disconnect(reason="lease expired: register again")))
    handle(s, QueuedTaken(60.0, ("q1",), "re-register"))
    assert isinstance(sent(acts)[-1], Ready)
    handle(s, Answered(60.1, (("r1", Failure(id="r1", code="error")), ("r2", Failure(id="r2", code="error")))))
    assert not s.outstanding


def test_stop_when_idle_hands_back_the_queue_and_ends():
    s = started()
    handle(s, Received(0.1, job("q")))
    _, acts = handle(s, StopRequested(1.0))
    assert acts == [TakeQueued("stop", 0)] and s.phase is Phase.DRAINING
    _, acts = handle(s, QueuedTaken(1.0, ("q",), "stop"))
    (d,) = sent(acts)
    assert (d.handback, d.final, d.reason) == (["q"], False, "worker stopping")
    _, acts = handle(s, Tick(1.0))
    assert isinstance(acts[-1], Exit) and s.phase is Phase.STOPPED
    (d,) = sent(acts)
    assert (d.handback, d.final) == ([], True) and not any(isinstance(a, AbortAll) for a in acts)
    assert handle(s, Tick(2.0))[1] == [] and handle(s, StopRequested(2.0))[1] == []


def test_stop_finishes_running_jobs_within_grace_and_hands_back_new_ones():
    s = started()
    handle(s, Received(0.1, job("run")))
    handle(s, StopRequested(1.0))
    handle(s, QueuedTaken(1.0, (), "stop"))
    _, acts = handle(s, Received(1.5, job("late")))
    assert [(m.handback, m.final) for m in sent(acts)] == [(["late"], False)] and "late" not in s.outstanding
    _, acts = handle(s, Tick(2.0))
    assert not any(isinstance(a, Exit) for a in acts)
    assert sent(handle(s, Tick(3.0))[1]) == [Heartbeat()]  # draining, still heartbeating
    assert not any(isinstance(a, TakeQueued) for a in handle(s, Tick(8.0))[1])  # no reconnect while draining
    handle(s, Answered(8.5, (("run", [b"P"]),)))
    _, acts = handle(s, Tick(8.5))
    assert isinstance(acts[-1], Exit) and [m.handback for m in sent(acts)] == [[]]


def test_stop_grace_over_aborts_and_hands_back_the_running_jobs():
    s = started()
    handle(s, Received(0.1, job("slow2")))
    handle(s, Received(0.1, job("slow1")))
    handle(s, StopRequested(1.0))
    handle(s, QueuedTaken(1.0, (), "stop"))
    assert not any(isinstance(a, Exit) for a in handle(s, Tick(11.0))[1])  # exactly grace_s: not yet
    _, acts = handle(s, Tick(11.01))
    assert AbortAll() in acts and isinstance(acts[-1], Exit)
    (d,) = sent(acts)
    assert (d.handback, d.final, d.reason) == (["slow1", "slow2"], True, "worker stopped")
    assert any(isinstance(a, Log) and "grace" in a.text for a in acts)


def test_stop_while_backing_off_reconnects_at_once_to_say_goodbye():
    s = started()
    handle(s, Tick(3.5))
    assert s.phase is Phase.BACKOFF
    _, acts = handle(s, StopRequested(3.6))
    assert acts[0] == Connect("w/2") and isinstance(sent(acts)[0], Ready) and acts[-1] == TakeQueued("stop", 1)
    assert s.phase is Phase.DRAINING


def test_malformed_messages_are_counted_logged_and_answered_with_an_error():
    s = started()
    _, acts = handle(s, Malformed(2.0, "malformed", "job: field 'gp' must be int" + "x" * 2000, request_id="j9"))
    (log_line,) = [a for a in acts if isinstance(a, Log)]
    assert log_line.peer == "broker" and "'gp'" in log_line.text
    (err,) = sent(acts)
    assert (err.id, err.code) == ("j9", "malformed") and len(err.message) == 1000
    _, acts = handle(s, Malformed(2.5, "oversized", "message exceeds the limit", oversized=True))
    assert [m.code for m in sent(acts)] == ["oversized"]
    assert (s.stats["rejected_messages"], s.stats["oversized_dropped"]) == (2, 1)
    assert not any(isinstance(a, TakeQueued) for a in handle(s, Tick(5.0))[1])  # garbage is a sign of life


def test_ops_a_worker_does_not_accept_get_unexpected_and_broker_errors_are_logged():
    s = started()
    for msg in (Ready(worker="evil"), Result(id="r"), Failure(id="f")):
        (err,) = sent(handle(s, Received(0.1, msg))[1])
        assert isinstance(err, Error) and err.code == "unexpected" and err.id == msg.id and msg.op in err.message
    _, acts = handle(s, Received(0.2, Error(id="x", code="malformed", message="your heartbeat")))
    assert sent(acts) == [] and [a.level for a in acts] == [logging.WARNING]


def test_poll_timeout_follows_the_busy_turn_and_unknown_events_raise():
    s = started()
    handle(s, Received(0.1, job("a")))
    assert poll_timeout_s(s, 0.1, 0.002) == 0.002
    lazy = started(WorkerConfig("tcp://b", result_delay_s=0.0))
    handle(lazy, Received(0.1, job("a")))
    assert poll_timeout_s(lazy, 0.1, 0.002) == 0.5  # result_delay_s 0: the loop turns only for messages
    with pytest.raises(TypeError):
        handle(s, "not an event")
    assert handle(WorkerState(CFG, "w", KINDS), Tick(1.0))[1] == []  # before Start: nothing


MESSAGES = st.sampled_from([
    job("a"), job("b"), Job(id="n", kind="noop"), Job(id="z", kind="zzz"), Cancel(jobs=["a", "n", "q"]),
    Disconnect(reason="again"), Heartbeat(), Error(id="e", code="c", message="m"), Ready(), Result(id="a"),
])


@st.composite
def events(draw):
    kind = draw(st.sampled_from(["recv", "bad", "answer", "drop", "tick", "stop"]))
    return kind, draw(MESSAGES), draw(st.floats(0.0, 2.0))


@settings(max_examples=300, deadline=None)
@given(st.lists(events(), max_size=60))
def test_any_sequence_of_events_keeps_the_bookkeeping_consistent(seq):
    """Whatever the broker sends and whenever: handle never raises, outstanding never goes negative,
    every job handed on is answered or forgotten exactly once, and a stop always ends."""
    s = started()
    now = 0.0
    queue: list[str] = []    # what a shell would hold: enqueued, not yet started
    running: list[str] = []
    for kind, msg, dt in seq:
        now += dt
        if kind == "recv":
            ev = Received(now, msg)
        elif kind == "bad":
            ev = Malformed(now, "malformed", "junk")
        elif kind == "answer" and running:
            ev = Answered(now, ((running.pop(0), [b"P"]),))
        elif kind == "drop" and queue:
            ev = Dropped(now, (queue.pop(0),))
        elif kind == "stop":
            ev = StopRequested(now)
        else:
            ev = Tick(now)
        todo = [ev]
        while todo:
            _, acts = handle(s, todo.pop())
            for a in acts:
                if isinstance(a, Enqueue):
                    (running if len(running) < 2 else queue).append(a.job.id)
                elif isinstance(a, RunInline):
                    todo.append(Answered(now, ((a.job.id, Result(id=a.job.id)),)))
                elif isinstance(a, TakeQueued):
                    taken, queue[:] = tuple(queue), []
                    todo.append(QueuedTaken(now, taken, a.purpose))
        assert all(n > 0 for n in s.outstanding.values())
        assert sorted(s.outstanding.elements()) == sorted(queue + running + [j for j, _ in s.held])
    if s.phase is Phase.STOPPED:
        return
    for a in handle(s, StopRequested(now))[1]:
        if isinstance(a, TakeQueued):
            handle(s, QueuedTaken(now, tuple(queue), "stop"))
    _, acts = handle(s, Tick(now + CFG.grace_s + 1.0))
    assert s.phase is Phase.STOPPED and isinstance(acts[-1], Exit)
    assert sent(acts)[-1].handback == sorted(set(running))  # what still runs goes back to the broker
