"""``femdem serve`` hosting the broker: real API process, real executor, real worker processes.

The docker-compose topology on loopback: ``femdem serve --workers 0 --broker tcp://...`` plus two
separate ``femdem worker`` processes; a reduced demo scene submitted over REST runs on them. The API
process is then SIGKILLed mid-run and restarted: the run is listed as interrupted, ``POST
/v1/runs/{id}/resume`` completes it and its results equal the embedded run's bitwise.
"""
from __future__ import annotations

import httpx
import pytest
from run_helpers import (ServeProcess, assert_same_results, small_scene_dict, start_worker,
                         stop_process, wait_until)


pytestmark = pytest.mark.timeout(300)



def _run(api: ServeProcess, run_id: str) -> dict:
    return httpx.get(f"{api.url}/v1/runs/{run_id}", timeout=10).json()


def _wait_workers(api, n: int, timeout_s: float, what: str) -> None:
    """Wait until ``api``'s broker lists ``n`` workers (``GET /v1/workers``)."""
    wait_until(lambda: len(httpx.get(api.url + "/v1/workers", timeout=5).json()["data"]) == n, timeout_s, what)


def test_serve_workers0_external_workers_sigkill_and_resume(tmp_path) -> None:
    from femdem_macro.runner import execute
    from femdem_protocol.scene import parse_scene

    # 5 steps, so that the kill after the first one lands mid-run (with one job per Gauss
    # point a step of the 2-step scene took less than the test's polling and metrics requests)
    scene = small_scene_dict()
    scene["solver"]["macro"].update(initial_increment=0.2, max_increment=0.2)
    reference = tmp_path / "reference"
    assert execute(parse_scene(scene, source="test"), reference, workers=0)["steps"] == 5
    data, store = tmp_path / "data", f"local:{tmp_path / 'store'}"
    api = ServeProcess(data, store, workers=0).start()
    workers = [start_worker(api.broker_url, store, "--health-file", str(tmp_path / f"w{i}.alive"),
                            log=tmp_path / f"worker-{i}.log") for i in range(2)]
    second = None
    try:
        _wait_workers(api, 2, 120, "two workers registered with the API's broker")
        r = httpx.post(api.url + "/v1/runs", json=scene, timeout=10)
        assert r.status_code == 202, r.text
        run_id = r.json()["id"]
        wait_until(lambda: (_run(api, run_id)["step"] or 0) >= 1, 120, "the first converged step")
        metrics = httpx.get(api.url + "/metrics", timeout=5).text
        assert "femdem_jobs_total" in metrics and "femdem_job_latency_seconds_count" in metrics
        assert "femdem_workers 2" in metrics and "femdem_job_queue_depth" in metrics
        api.kill()

        second = ServeProcess(data, store, workers=0, port=api.port, broker_port=api.broker_port).start()
        run = _run(second, run_id)
        assert run["state"] == "interrupted", run
        _wait_workers(second, 2, 60, "the workers re-registered with the restarted broker")
        r = httpx.post(f"{second.url}/v1/runs/{run_id}/resume", timeout=10)
        assert r.status_code == 202, r.text
        done = wait_until(lambda: (lambda j: j if j["state"] in ("completed", "failed") else None)(
            _run(second, run_id)), 200, "the resumed run to finish")
        assert done["state"] == "completed", done
        assert done["summary"]["resumed_from_step"] >= 1
    finally:
        for p in (api, second):
            if p is not None:
                p.stop()
        for w in workers:
            stop_process(w)
    assert_same_results(reference, data / "runs" / run_id)


def test_serve_with_local_workers_runs_a_scene(reference, tmp_path) -> None:
    data = tmp_path / "data"
    api = ServeProcess(data, "", workers=2).start()
    try:
        _wait_workers(api, 2, 120, "the two local workers")
        r = httpx.post(api.url + "/v1/runs", json=small_scene_dict(), timeout=10)
        assert r.status_code == 202, r.text
        run_id = r.json()["id"]
        done = wait_until(lambda: (lambda j: j if j["state"] in ("completed", "failed") else None)(
            _run(api, run_id)), 200, "the run to finish")
        assert done["state"] == "completed", done
        jobs = httpx.get(api.url + "/metrics", timeout=5).text
        assert 'femdem_jobs_total{status="done"}' in jobs, jobs
        bad = small_scene_dict()
        bad["material"]["n_grains"] = -5
        r = httpx.post(api.url + "/v1/runs", json=bad, timeout=10)
        assert r.status_code == 422 and "n_grains" in r.text
    finally:
        api.stop()
    assert api.proc.returncode == 0
    assert_same_results(reference, data / "runs" / run_id)
