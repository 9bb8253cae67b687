"""What a user does: ``docker compose up --build --scale rve-worker=4``, submit the demo over REST,
follow its events, fetch the curve, then ``docker compose down -v``.

The run through four worker containers equals ``femdem run scenes/demo-two-scale.toml`` (embedded)
bit for bit, and ``down -v`` leaves no container, network or volume of the project behind.
"""
from __future__ import annotations

import json

import pytest
from compare import assert_curve_equal, assert_results_equal, assert_steps_complete
from compose_stack import DEMO, Stack, metric

pytestmark = [pytest.mark.docker, pytest.mark.timeout(1500)]


def test_compose_up_scale_4_runs_the_demo_like_the_embedded_run(docker_engine, reference) -> None:
    stack = Stack()
    try:
        stack.up(4, build=True)
        stack.wait_ready(4)
        run_id = stack.api.submit(DEMO.read_text())
        events = stack.api.events(run_id)
        run = stack.api.run(run_id)
        assert run["state"] == "completed", run
        assert_steps_complete(events, len(reference["steps"]))
        assert events[-1]["event"] == "state" and events[-1]["data"]["state"] == "completed", events[-1]
        assert_curve_equal(stack.api.curve(run_id), reference)
        doc = json.loads(stack.read_file("api", f"/data/runs/{run_id}/results.json"))
        assert_results_equal(doc, reference)
        metrics = stack.api.metrics()
        assert metric(metrics, "femdem_workers") == 4, metrics
        assert metric(metrics, "femdem_jobs_total", '{status="done"}') >= 16 * len(reference["steps"])
    finally:
        stack.down()
    assert stack.leftovers() == {"containers": [], "networks": [], "volumes": []}
