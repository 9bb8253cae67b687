"""A run's state says what happened: ``completed`` only when the loading program finished,
``stopped`` with its reason otherwise; the same over REST, in the event stream and in the CLI's
exit code.

The runs are real (``femdem_macro.runner.execute`` in the API process, the analytic neo-Hookean
plate, no DEM): the plate compressed by 150 % of its height degenerates its elements (a principal
stretch below 1/50, then det F <= 0), the stepping cuts the increment below ``min_increment`` and
the driver stops with the reason.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from api_test_helpers import PLATE, wait_for_state
from femdem_macro.api.config import Settings
from femdem_macro.api.main import create_app

ROOT = Path(__file__).resolve().parents[2]


def _plate_toml(uy: float) -> str:
    """The elastic plate example on a 2 x 2 mesh with the top displaced by ``uy`` [m], as TOML."""
    text = PLATE.read_text()
    for old, new in (("nx = 4", "nx = 2"), ("ny = 8", "ny = 2"), ("uy = -0.02", f"uy = {uy!r}"),
                     ("[solver.macro]", "[solver.macro]\nmin_increment = 0.01")):
        assert old in text, old
        text = text.replace(old, new)
    return text


def _plate(uy: float) -> dict:
    return tomllib.loads(_plate_toml(uy))


@pytest.fixture
def real_client(tmp_path: Path):
    app = create_app(Settings(data_dir=tmp_path / "data", sse_poll_s=0.02, workers=0))
    with TestClient(app) as client:
        yield client


def test_a_run_that_stops_is_stopped_with_its_reason(real_client: TestClient) -> None:
    run_id = real_client.post("/v1/runs", json=_plate(-0.15)).json()["id"]
    run = wait_for_state(real_client, run_id, {"completed", "stopped", "failed", "cancelled"}, timeout_s=180)
    assert run["state"] == "stopped", run
    assert run["error"] is None
    # the driver refuses the element before any material sees it: degenerate (a principal stretch
    # below 1/50) or inverted (det F <= 0), whichever the cut steps reach first
    assert "step below dt_min" in run["stop_reason"]
    assert "degenerate element" in run["stop_reason"] or "inverted element" in run["stop_reason"]
    assert run["summary"]["completed"] is False
    assert run["stop_reason"] == run["summary"]["stop"]["reason"]
    assert 0.0 < run["load_factor"] < 1.0 and run["progress"] < 1.0
    # the state event says it too, with the reason, and the list filters by it
    events = real_client.get(f"/v1/runs/{run_id}/events", headers={"Accept": "text/event-stream"})
    states = [json.loads(line[5:]) for line in events.text.splitlines()
              if line.startswith("data:") and '"state"' in line]
    last = [e for e in states if e.get("type") == "state"][-1]
    assert last["state"] == "stopped" and last["reason"] == run["stop_reason"]
    listed = real_client.get("/v1/runs", params={"state": "stopped"}).json()
    assert [r["id"] for r in listed["data"]] == [run_id]
    assert real_client.get("/v1/stats").json()["runs_by_state"]["stopped"] == 1


def test_a_run_that_finishes_is_completed(real_client: TestClient) -> None:
    run_id = real_client.post("/v1/runs", json=_plate(-0.002)).json()["id"]
    run = wait_for_state(real_client, run_id, {"completed", "stopped", "failed", "cancelled"}, timeout_s=180)
    assert run["state"] == "completed", run
    assert run["stop_reason"] is None and run["error"] is None
    assert run["summary"]["completed"] is True and run["progress"] == 1.0


def test_cli_exit_code_of_a_stopped_run_is_3(tmp_path: Path) -> None:
    scene = tmp_path / "stops.toml"
    scene.write_text(_plate_toml(-0.15))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "femdem_protocol", "run", str(scene), "--out", str(out),
                        "--workers", "0"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 3, r.stderr
    assert "stopped: step below dt_min" in r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] is False
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "stopped"


def test_cancel_stops_a_run_inside_its_dem_jobs(tmp_path: Path) -> None:
    """A run whose RVE jobs take 10^7 DEM steps each (hours) is cancelled over REST: the DEM loop
    stops at its next batch of steps, the run ends 'cancelled' (issue 20, item 4)."""
    demo = tomllib.loads((ROOT / "scenes" / "demo-two-scale.toml").read_text())
    demo["material"]["n_grains"] = 60
    demo["solver"]["dem"]["fixed_steps"] = 10_000_000
    app = create_app(Settings(data_dir=tmp_path / "data", sse_poll_s=0.02, workers=0))
    with TestClient(app) as client:
        run_id = client.post("/v1/runs", json=demo).json()["id"]
        wait_for_state(client, run_id, {"running"}, timeout_s=60)
        # the RVE is prepared in the driver, then the first increment's DEM jobs start
        deadline = time.monotonic() + 120
        while not any("RVE" in str(e.data.get("message", "")) for e in app.state.run_store.events_after(run_id, 0)):
            assert time.monotonic() < deadline, "no RVE preparation event"
            time.sleep(0.05)
        assert client.post(f"/v1/runs/{run_id}/cancel").status_code == 202
        run = wait_for_state(client, run_id, {"cancelled", "completed", "stopped", "failed"}, timeout_s=120)
        assert run["state"] == "cancelled", run
        assert run["step"] is None  # no increment finished: it was stopped inside the DEM loop

