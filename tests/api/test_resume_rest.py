"""Resume over REST of a run that failed for a retryable reason (issue 20 item 8).

The real executor (``femdem_macro.runner.execute``, RVEs in the API process) stores its snapshots in
a private ``redis-server`` that the test SIGKILLs after the first committed step and keeps down
until the run has failed; restarted on its AOF, ``POST /resume`` finishes the run from its last
committed step, and its curve equals that of an uninterrupted run of the same scene bit for bit.
A failure that a resume would repeat (a numerical one) stays refused with 409.
"""

from __future__ import annotations

import tomllib

import pytest
from api_test_executor import SlowExecutor
from api_test_helpers import ROOT, wait_for_state
from femdem_macro.api.executor import is_retryable

DEMO = ROOT / "scenes" / "demo-two-scale.toml"
FINISHED = {"completed", "stopped", "failed", "cancelled"}


def small_scene(steps: int = 4) -> dict:
    """The demo scene reduced: 60 grains, top displaced by -1 mm in ``steps`` equal steps, no files."""
    d = tomllib.loads(DEMO.read_text(encoding="utf-8"))
    d["name"] = "demo-resume-rest"
    d["material"]["n_grains"] = 60
    for bc in d["macro"]["displacements"]:
        if bc["face"] == "top":
            bc["uy"] = -0.001
    d["solver"]["macro"].update(initial_increment=1.0 / steps, max_increment=1.0 / steps)
    d["output"] = {**d.get("output", {}), "figures": False, "vtk": False}
    return d


def test_a_numerical_failure_is_not_resumable(make_client, plate_scene) -> None:
    client = make_client(SlowExecutor(steps=5, delay_s=0.01, fail_at=3))
    run_id = client.post("/v1/runs", json=plate_scene).json()["id"]
    run = wait_for_state(client, run_id, {"failed"})
    assert run["summary"] == {"failure": {"type": "RuntimeError", "retryable": False}}
    r = client.post(f"/v1/runs/{run_id}/resume")
    assert r.status_code == 409
    assert "failed for a reason a resume would repeat" in r.json()["detail"]


def test_outages_are_retryable_and_bugs_are_not() -> None:
    import redis.exceptions
    from femdem_macro.service.client import BrokerUnavailable

    assert is_retryable(redis.exceptions.ConnectionError("Connection refused"))
    assert is_retryable(BrokerUnavailable("no answer for 12 s"))
    assert is_retryable(ConnectionRefusedError(111, "refused"))
    try:
        try:
            raise redis.exceptions.TimeoutError("timed out")
        except redis.exceptions.TimeoutError as exc:
            raise RuntimeError("the step's snapshots could not be written") from exc
    except RuntimeError as wrapped:
        assert is_retryable(wrapped)
    assert not is_retryable(ValueError("macro.mesh.nx: too large"))
    assert not is_retryable(RuntimeError("Newton did not converge"))


@pytest.mark.redis
@pytest.mark.timeout(900)  # 60 s alone on the 2-core host, 165 s while other suites ran
def test_store_outage_then_resume_over_rest(make_client, redis_server) -> None:
    from femdem_macro.api.deps import default_executor

    client = make_client(default_executor, workers=0, store_url=redis_server.url, broker_url="")
    scene = small_scene()

    reference = client.post("/v1/runs", json=scene).json()["id"]
    assert wait_for_state(client, reference, FINISHED, timeout_s=300)["state"] == "completed"

    run_id = client.post("/v1/runs", json=scene).json()["id"]
    wait_for_state_and(client, run_id, lambda r: (r["step"] or 0) >= 1, "the first committed step")
    redis_server.kill()  # SIGKILL mid-run: step 2's snapshots cannot be written
    try:
        failed = wait_for_state(client, run_id, FINISHED, timeout_s=300)
    finally:
        redis_server.start()  # same port and data directory: the AOF is replayed
    print(f"the outage failed the run at step {failed['step']}: {failed['error'][:200]}")
    assert failed["state"] == "failed", failed
    assert failed["summary"]["failure"]["retryable"] is True, failed
    steps_before = failed["step"]
    assert 1 <= steps_before < 4

    r = client.post(f"/v1/runs/{run_id}/resume")
    assert r.status_code == 202, r.text
    done = wait_for_state(client, run_id, FINISHED, timeout_s=300)
    assert done["state"] == "completed", done
    assert done["attempts"] == 2 and done["error"] is None
    assert done["summary"]["resumed_from_step"] >= 1

    curve = client.get(f"/v1/runs/{run_id}/curve").json()["points"]
    ref = client.get(f"/v1/runs/{reference}/curve").json()["points"]
    assert [p["step"] for p in curve] == [1, 2, 3, 4]
    keys = ("load_factor", "axial_strain", "deviatoric_stress", "volumetric_strain")
    assert [[p[k] for k in keys] for p in curve] == [[p[k] for k in keys] for p in ref]


def wait_for_state_and(client, run_id: str, predicate, what: str, timeout_s: float = 300.0) -> dict:
    """Poll the run until ``predicate(run)``; fail naming ``what`` (or the run's end) otherwise."""
    import time

    deadline = time.monotonic() + timeout_s
    while True:
        run = client.get(f"/v1/runs/{run_id}").json()
        if predicate(run):
            return run
        if run["state"] in FINISHED or time.monotonic() > deadline:
            raise AssertionError(f"run {run_id} ({run['state']}) never reached {what}")
        time.sleep(0.02)
