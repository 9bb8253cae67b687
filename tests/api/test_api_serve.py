"""``femdem serve`` starts the API (real uvicorn); the real executor runs the elastic plate scene."""

from __future__ import annotations

import importlib.util
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from api_test_helpers import PLATE, wait_for_state
from ready_helpers import free_port, wait_ready

FEMDEM = Path(sys.executable).with_name("femdem")


@pytest.mark.timeout(60)
def test_femdem_serve_answers_and_stops_on_sigterm(tmp_path: Path) -> None:
    if not FEMDEM.exists():
        pytest.skip(f"{FEMDEM} not installed (pip install -e ./protocol)")
    port = free_port()
    proc = subprocess.Popen([str(FEMDEM), "serve", "--port", str(port), "--data", str(tmp_path / "data"),
                             "--workers", "0", "--broker", "tcp://127.0.0.1:*"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        url = f"http://127.0.0.1:{port}"
        try:
            wait_ready(url, proc, timeout_s=30, what="femdem serve")
        except RuntimeError as exc:
            out = proc.stdout.read().decode()[-2000:] if proc.poll() is not None else ""
            raise AssertionError(f"{exc}\n{out}") from exc
        assert httpx.get(url + "/healthz").json() == {"status": "ok"}
        assert httpx.get(url + "/ui").status_code == 200
        assert (tmp_path / "data" / "runs.sqlite3").exists()
    finally:
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=20)
    # uvicorn shuts down cleanly, then re-raises the signal it caught (exit status -SIGTERM).
    assert proc.returncode in (0, -signal.SIGTERM), out.decode()[-2000:]
    assert "Application shutdown complete" in out.decode()


@pytest.mark.timeout(300)
def test_real_executor_runs_the_elastic_plate(make_client) -> None:
    """Integration with ``femdem_macro.runner.execute`` (skipped until that module exists)."""
    if importlib.util.find_spec("femdem_macro.runner") is None:
        pytest.skip("femdem_macro.runner is not written yet")
    from femdem_macro.api.executor import default_executor

    client = make_client(default_executor, workers=0)
    r = client.post("/v1/runs", content=PLATE.read_bytes(), headers={"Content-Type": "application/toml"})
    assert r.status_code == 202
    run = wait_for_state(client, r.json()["id"], {"completed", "failed", "cancelled"}, timeout_s=280)
    assert run["state"] == "completed", run["error"]
    points = client.get(f"/v1/runs/{run['id']}/curve").json()["points"]
    assert points and points[-1]["load_factor"] == pytest.approx(1.0)
    assert all(p["newton_iterations"] is not None for p in points)
    assert run["progress"] == 1.0 and run["step"] == points[-1]["step"]
