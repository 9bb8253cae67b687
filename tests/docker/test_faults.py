"""Worker scaling and faults on one real compose stack, driven with the Docker SDK.

Each scenario submits scenes/demo-two-scale.toml over REST, injects its fault after the first
committed step, follows the run's events to the end and requires: the run completed, every step
1..N has its step event (none lost; only a resumed run may redo steps after its checkpoint), and
the curve (REST) and results.json (curve and per-step Gauss-point P) equal the embedded run's bit
for bit. What each scenario saw (wall time, broker counters from /metrics, log lines) is written
to ``$FEMDEM_DOCKER_REPORT`` (default out/docker-faults.json) for docs/service.md.

Broker liveness: heartbeat 1 s, a worker silent for 3 heartbeats is dead (docs/service.md).
"""
from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path

import httpx
import pytest
from compare import assert_curve_equal, assert_results_equal
from compose_stack import DEMO, ROOT, Stack, metric, wait_until

pytestmark = [pytest.mark.docker, pytest.mark.timeout(900)]

EXPIRY_S = 3.0       # BrokerConfig: heartbeat_s 1.0 x liveness 3
COUNTERS = ("workers_registered", "workers_expired", "workers_lost", "workers_disconnected",
            "redispatched", "handed_back", "duplicates_dropped", "timeouts", "send_failures", "failed_error")
REPORT = Path(os.environ.get("FEMDEM_DOCKER_REPORT", ROOT / "out" / "docker-faults.json"))
LOG_PATTERN = re.compile(r"(?i)(expired|dead|lost|reconnect|retry|retrying|interrupted|resum|hand|error|warn)")


@pytest.fixture(scope="module")
def stack(docker_engine, images):
    s = Stack()
    try:
        s.up(2)
        s.wait_ready(2)
        yield s
    finally:
        s.down()
        left = s.leftovers()
        assert left == {"containers": [], "networks": [], "volumes": []}, left


def _counters(stack: Stack) -> dict[str, float]:
    text = stack.api.metrics()
    out = {k: metric(text, "femdem_broker_" + k) or 0.0 for k in COUNTERS}
    out["jobs_done"] = metric(text, "femdem_jobs_total", '{status="done"}') or 0.0
    out["workers"] = metric(text, "femdem_workers") or 0.0
    return out


def _step(stack: Stack, run_id: str) -> int:
    return stack.api.run(run_id)["step"] or 0


def _busy_worker(stack: Stack):
    """A worker container with a job assigned right now (``/v1/workers`` lists its jobs)."""
    def find():
        busy = {w["name"].split("-")[0] for w in stack.api.get("/v1/workers").json()["data"]
                if w.get("in_flight")}
        for c in stack.containers("rve-worker"):
            if c.id[:12] in busy:
                return c
        return None
    return wait_until(find, 120, "a worker container with a job in flight", every_s=0.05)


def _record(name: str, wall_s: float, before: dict, after: dict, stack: Stack, notes: dict) -> dict:
    # the broker lives in the API process: after an API restart its counters start from zero
    reset = any(after[k] < before[k] for k in after if k != "workers")
    delta = {k: after[k] - (0.0 if reset else before[k]) for k in after if k != "workers"}
    notes = {**notes, "broker_counters_reset": reset}
    logs = {svc: [ln for ln in stack.logs(svc, tail=400).splitlines() if LOG_PATTERN.search(ln)][-12:]
            for svc in ("api", "rve-worker", "redis")}
    entry = {"scenario": name, "wall_s": round(wall_s, 1), "metrics_delta": delta,
             "workers_after": after["workers"], "notes": notes, "log_lines": logs}
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    doc = json.loads(REPORT.read_text()) if REPORT.exists() else {"scenarios": []}
    doc["scenarios"] = [s for s in doc["scenarios"] if s["scenario"] != name] + [entry]
    REPORT.write_text(json.dumps(doc, indent=1))
    print(json.dumps(entry, indent=1))
    return entry


def _run(stack: Stack, reference: dict, name: str, fault, *, redo_allowed: bool = False) -> dict:
    """Submit the demo, call ``fault(run_id) -> notes`` once its first step is committed, finish."""
    before = _counters(stack)
    t0 = time.monotonic()
    run_id = stack.api.submit(DEMO.read_text())
    wait_until(lambda: _step(stack, run_id) >= 1, 300, "the first committed step")
    notes = fault(run_id) or {}
    events = stack.api.events(run_id)
    run = stack.api.run(run_id)
    wall = time.monotonic() - t0
    assert run["state"] == "completed", run
    n = len(reference["steps"])
    steps = [e["data"]["step"] for e in events if e["event"] == "step"]
    if redo_allowed:
        assert sorted(set(steps)) == list(range(1, n + 1)), steps
    else:
        assert steps == list(range(1, n + 1)), steps
    assert_curve_equal(stack.api.curve(run_id), reference)
    assert_results_equal(json.loads(stack.read_file("api", f"/data/runs/{run_id}/results.json")), reference)
    entry = _record(name, wall, before, _counters(stack), stack, {**notes, "run": run_id,
                                                                     "summary_resumed_from": run["summary"].get(
                                                                         "resumed_from_step")})
    return entry


def test_scale_1_to_4_and_back_to_1_mid_run(stack, reference) -> None:
    stack.scale(1)
    wait_until(lambda: stack.api.workers() == 1, 120, "one registered worker")

    def fault(run_id):
        s0 = _step(stack, run_id)
        stack.scale(4)
        wait_until(lambda: stack.api.workers() == 4, 180, "four registered workers")
        at4 = _step(stack, run_id)
        wait_until(lambda: _step(stack, run_id) >= at4 + 2, 300, "two steps on four workers")
        stack.scale(1)
        wait_until(lambda: stack.api.workers() == 1, 120, "back to one registered worker")
        return {"step_at_scale_up": s0, "step_at_4": at4, "step_at_scale_down": _step(stack, run_id)}

    entry = _run(stack, reference, "scale 1 -> 4 -> 1", fault)
    assert entry["metrics_delta"]["workers_registered"] >= 3
    stack.scale(2)
    stack.wait_ready(2)


def test_sigkill_a_worker_mid_job_three_times(stack, reference) -> None:
    def fault(run_id):
        killed = []
        for _ in range(3):
            c = _busy_worker(stack)
            c.kill(signal="SIGKILL")
            killed.append((c.name, _step(stack, run_id)))
            wait_until(lambda: stack.api.workers() == 1, 60, "the broker to drop the killed worker")
            # Docker counts `docker kill` as a stop: restart: unless-stopped does not bring the
            # container back (it does for a worker that dies by itself), so start it as it would
            c.reload()
            assert c.status == "exited" and c.attrs["State"]["ExitCode"] == 137, c.attrs["State"]
            c.start()
            wait_until(lambda: stack.api.workers() == 2, 180, "two registered workers after the kill")
        return {"killed": killed}

    entry = _run(stack, reference, "SIGKILL a worker mid-job x3", fault)
    d = entry["metrics_delta"]
    assert d["workers_expired"] + d["workers_lost"] >= 3, d
    assert d["redispatched"] >= 3, d
    stack.wait_ready(2)


def test_paused_worker_loses_its_job_and_comes_back(stack, reference) -> None:
    def fault(run_id):
        c = _busy_worker(stack)
        c.pause()
        t = time.monotonic()
        wait_until(lambda: stack.api.workers() == 1, 60, "the paused worker declared dead")
        dead_after = time.monotonic() - t
        time.sleep(EXPIRY_S)
        c.unpause()
        wait_until(lambda: stack.api.workers() == 2, 120, "the unpaused worker registered again")
        return {"paused": c.name, "declared_dead_after_s": round(dead_after, 1)}

    entry = _run(stack, reference, "pause a worker, unpause", fault)
    d = entry["metrics_delta"]
    assert d["workers_expired"] >= 1 and d["redispatched"] >= 1, d


def test_worker_cut_off_the_network_longer_than_the_heartbeat_timeout(stack, reference) -> None:
    def fault(run_id):
        c = _busy_worker(stack)
        net = stack.network()
        net.disconnect(c, force=True)
        t = time.monotonic()
        wait_until(lambda: stack.api.workers() == 1, 60, "the cut-off worker declared dead")
        dead_after = time.monotonic() - t
        time.sleep(2 * EXPIRY_S)
        net.connect(c)
        wait_until(lambda: stack.api.workers() == 2, 180, "the reconnected worker registered again")
        return {"disconnected": c.name, "declared_dead_after_s": round(dead_after, 1),
                "cut_s": round(time.monotonic() - t, 1)}

    entry = _run(stack, reference, "network disconnect > heartbeat timeout", fault)
    d = entry["metrics_delta"]
    assert d["workers_expired"] + d["workers_lost"] >= 1 and d["redispatched"] >= 1, d


def test_redis_restart_mid_run(stack, reference) -> None:
    def fault(run_id):
        s = _step(stack, run_id)
        stack.container("redis").restart(timeout=10)
        wait_until(lambda: stack.healthy("redis", 1), 120, "redis healthy again")
        return {"step_at_restart": s}

    _run(stack, reference, "restart redis (AOF)", fault)


def test_api_restart_mid_run_keeps_the_run(stack, reference) -> None:
    def fault(run_id):
        s = _step(stack, run_id)
        stack.container("api").restart(timeout=30)
        wait_until(stack.api.ready, 180, "the restarted API ready")
        state = stack.api.run(run_id)["state"]
        resumed = False
        if state == "interrupted":   # the run is kept; resume it as `femdem serve` on one host says
            r = httpx.post(f"{stack.api.url}/v1/runs/{run_id}/resume", timeout=10)
            assert r.status_code == 202, r.text
            resumed = True
        else:
            assert state in ("running", "queued", "completed"), state
        wait_until(lambda: stack.api.workers() == 2, 180, "the workers registered with the restarted broker")
        return {"step_at_restart": s, "state_after_restart": state, "resumed_by_post": resumed}

    entry = _run(stack, reference, "restart the API container", fault, redo_allowed=True)
    step_at_restart = entry["notes"]["step_at_restart"]
    resumed_from = entry["notes"]["summary_resumed_from"]
    assert resumed_from is not None and resumed_from >= step_at_restart, entry["notes"]
