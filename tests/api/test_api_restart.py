"""A real uvicorn process killed with SIGKILL mid-run loses nothing: the run is interrupted, then resumes."""

from __future__ import annotations

import json
import time

import httpx
import pytest
from api_test_helpers import PLATE, ApiProcess


def wait_until(predicate, timeout_s: float = 20.0, what: str = "condition"):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def sse_ids(url: str, last_event_id: int) -> list[tuple[int, dict]]:
    """(id, data) of the frames of a finished run's stream, after ``last_event_id``."""
    frames, current = [], {}
    with httpx.stream("GET", url, headers={"Last-Event-ID": str(last_event_id)}, timeout=20) as r:
        for line in r.iter_lines():
            if line.startswith("id:"):
                current["id"] = int(line[3:])
            elif line.startswith("data:"):
                current["data"] = json.loads(line[5:])
            elif not line and "id" in current:
                frames.append((current["id"], current["data"]))
                current = {}
    return frames


@pytest.mark.timeout(120)
def test_sigkill_mid_run_then_restart_and_resume(tmp_path) -> None:
    data = tmp_path / "data"
    first = ApiProcess(data, steps=200, delay_s=0.05).start()
    try:
        r = httpx.post(first.url + "/v1/runs", content=PLATE.read_bytes(), headers={
            "Content-Type": "application/toml", "Idempotency-Key": "restart-1"}, timeout=10)
        assert r.status_code == 202
        run_id = r.json()["id"]
        run_url = f"{first.url}/v1/runs/{run_id}"
        before = wait_until(lambda: (lambda j: j if (j["step"] or 0) >= 5 else None)(httpx.get(run_url).json()),
                            what="five converged steps")
    finally:
        first.kill()

    second = ApiProcess(data, port=first.port, steps=200, delay_s=0.005).start()
    try:
        listed = httpx.get(second.url + "/v1/runs").json()
        assert [r["id"] for r in listed["data"]] == [run_id]
        run = httpx.get(run_url).json()
        assert run["state"] == "interrupted" and run["step"] >= before["step"]
        assert run["error"] == "the API process stopped while the run was executing"
        # The same idempotency key still names the same run after the restart.
        again = httpx.post(second.url + "/v1/runs", content=PLATE.read_bytes(), headers={
            "Content-Type": "application/toml", "Idempotency-Key": "restart-1"})
        assert again.json()["id"] == run_id
        assert httpx.post(run_url + "/resume").status_code == 202
        done = wait_until(lambda: (lambda j: j if j["state"] in ("completed", "failed") else None)(
            httpx.get(run_url).json()), what="the resumed run to finish")
        assert done["state"] == "completed" and done["step"] == 200 and done["attempts"] == 2
        steps = [p["step"] for p in httpx.get(run_url + "/curve").json()["points"]]
        assert steps == list(range(1, 201))
        frames = sse_ids(run_url + "/events", run["last_event_id"])
        assert frames[0][0] == run["last_event_id"] + 1
        assert [i for i, _ in frames] == list(range(frames[0][0], frames[-1][0] + 1))
        assert frames[-1][1] == {"type": "state", "state": "completed"}
    finally:
        second.stop()
