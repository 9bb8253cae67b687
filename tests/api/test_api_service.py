"""Token guard, body limit, probes, metrics, workers, stats, example scenes and the dashboard's files."""

from __future__ import annotations

from api_test_helpers import wait_for_state


def test_token_guards_mutating_endpoints(make_client, plate_scene) -> None:
    client = make_client(token="s3cret")
    r = client.post("/v1/runs", json=plate_scene)
    assert r.status_code == 401 and r.headers["www-authenticate"] == "Bearer"
    assert client.post("/v1/runs", json=plate_scene, headers={"Authorization": "Bearer wrong"}).status_code == 401
    ok = client.post("/v1/runs", json=plate_scene, headers={"Authorization": "Bearer s3cret"})
    assert ok.status_code == 202
    run_id = ok.json()["id"]
    assert client.post(f"/v1/runs/{run_id}/cancel").status_code == 401
    assert client.post(f"/v1/runs/{run_id}/resume").status_code == 401
    assert client.get("/v1/runs").status_code == 200 and client.get(f"/v1/runs/{run_id}").status_code == 200


def test_token_from_environment(monkeypatch, make_client, plate_scene) -> None:
    monkeypatch.setenv("FEMDEM_API_TOKEN", "from-env")
    client = make_client()
    assert client.post("/v1/runs", json=plate_scene).status_code == 401
    assert client.post("/v1/runs", json=plate_scene, headers={"Authorization": "Bearer from-env"}).status_code == 202


def test_oversized_body_is_413(make_client, plate_scene) -> None:
    client = make_client(max_request_bytes=4096)
    big = dict(plate_scene, padding="x" * 5000)
    assert client.post("/v1/runs", json=big).status_code == 413

    def chunks():
        yield b'{"kind": "two-scale", "pad": "'
        for _ in range(10):
            yield b"y" * 1000
        yield b'"}'

    r = client.post("/v1/runs", content=chunks(), headers={"Content-Type": "application/json"})
    assert r.status_code == 413
    assert client.get("/v1/runs").json()["count"] == 0


def test_default_limit_is_one_mebibyte(client, plate_scene) -> None:
    big = dict(plate_scene, padding="x" * (1024 * 1024 + 1))
    assert client.post("/v1/runs", json=big).status_code == 413


def test_probes(client) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200 and ready.json()["checks"] == {"database": True, "run_threads": True, "broker": True}


def test_metrics_in_prometheus_text(client, plate_scene) -> None:
    run_id = client.post("/v1/runs", json=plate_scene).json()["id"]
    wait_for_state(client, run_id, {"completed"})
    r = client.get("/metrics")
    assert r.headers["content-type"].startswith("text/plain; version=0.0.4")
    text = r.text
    assert 'femdem_api_runs{state="completed"} 1' in text and 'femdem_api_runs{state="queued"} 0' in text
    assert 'femdem_api_requests_total{method="POST",route="/v1/runs",status="202"} 1' in text
    assert 'route="/v1/runs/{run_id}"' in text
    assert 'femdem_jobs_total{status="done"} 12' in text and "femdem_job_queue_depth 2" in text
    assert "femdem_job_latency_seconds_count 13" in text and "femdem_job_latency_seconds_sum 1.3" in text
    assert "femdem_workers 1" in text and "femdem_broker_dispatched 14" in text
    for line in text.splitlines():  # every sample line is "name{labels} value"
        assert line.startswith("#") or len(line.rsplit(" ", 1)) == 2


def test_workers_and_stats(client) -> None:
    workers = client.get("/v1/workers").json()
    assert workers == {"data": [{"name": "w1", "capacity": 2}], "count": 1}
    first = client.get("/v1/stats").json()
    assert first["workers"] == 1 and first["jobs_total"] == 13 and first["queue_depth"] == 2
    assert client.get("/v1/stats").json()["jobs_per_s"] == 0.0


def test_broken_worker_registry_is_503(make_client) -> None:
    client = make_client()

    def broken() -> list:
        raise ConnectionError("broker gone")

    client.app.state.workers_source = broken
    r = client.get("/v1/workers")
    assert r.status_code == 503 and "broker gone" in r.json()["detail"]
    assert client.get("/metrics").status_code == 200


def test_example_scenes(client) -> None:
    examples = client.get("/v1/scenes/examples").json()
    names = [e["name"] for e in examples["data"]]
    assert "elastic-plate-neo-hookean" in names and examples["count"] == len(names)
    plate = next(e for e in examples["data"] if e["name"] == "elastic-plate-neo-hookean")
    assert plate["kind"] == "two-scale" and "neo-hookean" in plate["toml"]


def test_dashboard_is_served(client) -> None:
    r = client.get("/", follow_redirects=False)
    assert r.status_code == 307 and r.headers["location"] == "/ui"
    page = client.get("/ui")
    assert page.status_code == 200 and "femdem" in page.text
    assert client.get("/ui/static/dashboard.js").status_code == 200
    for asset in ("charts.js", "meshmap.js", "dashboard.css", "vendor/chart.min.js"):
        assert client.get(f"/ui/static/{asset}").status_code == 200, asset
        assert f"/ui/static/{asset}" in page.text, asset
    assert client.get("/ui/static/vendor/chart.min.js").text.startswith("/*!\n * Chart.js v3.9.1")


def test_openapi_lists_the_endpoints(client) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    for p in ("/v1/runs", "/v1/runs/{run_id}", "/v1/runs/{run_id}/cancel", "/v1/runs/{run_id}/resume",
              "/v1/runs/{run_id}/events", "/v1/runs/{run_id}/curve", "/v1/workers", "/healthz", "/metrics"):
        assert p in paths


def test_empty_token_means_no_token(monkeypatch, make_client, plate_scene) -> None:
    monkeypatch.setenv("FEMDEM_API_TOKEN", "")
    assert make_client().post("/v1/runs", json=plate_scene).status_code == 202
