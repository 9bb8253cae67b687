"""A run's files over HTTP and its live results: the real driver (``femdem_macro.runner.execute``)
on the elastic plate scene, held at a step so that the run is seen while it goes on."""

from __future__ import annotations

import csv
import io
import json
import os
import threading
import zipfile
from pathlib import Path

import numpy as np
import pytest
from api_test_executor import SlowExecutor
from api_test_helpers import PLATE, wait_for_state

from femdem_macro.api.executor import default_executor

HOLD_AT = 2  # the step at which the driver waits until the test has looked at the running run


class HeldExecutor:
    """The real executor, whose step event ``HOLD_AT`` waits for ``release`` (it is sent after the
    step's ``progress.json`` is written, so the run is then mid-way with steps 1..HOLD_AT on disk)."""

    def __init__(self) -> None:
        self.reached = threading.Event()
        self.release = threading.Event()

    def __call__(self, scene, out_dir: Path, *, on_event, **kwargs):
        def hook(event: dict) -> None:
            on_event(event)
            if event.get("type") == "step" and event.get("step") == HOLD_AT:
                self.reached.set()
                self.release.wait(120)

        return default_executor(scene, out_dir, on_event=hook, **kwargs)


def _plate_gauss_points() -> np.ndarray:
    """Closed form: Q8 cells of 0.0125 m × 0.0125 m (4 × 8 over 0.05 m × 0.1 m), 3×3 Gauss–Legendre
    points ξ ∈ {−√(3/5), 0, √(3/5)}; cell by cell (x fastest), then ξ_x fastest within the cell."""
    h = 0.0125
    xi = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
    pts = []
    for cy in range(8):
        for cx in range(4):
            for b in xi:
                for a in xi:
                    pts.append((cx * h + h * (1 + a) / 2, cy * h + h * (1 + b) / 2))
    return np.array(pts)


@pytest.mark.timeout(300)
def test_live_fields_files_and_archive_of_a_real_run(make_client) -> None:
    executor = HeldExecutor()
    client = make_client(executor, workers=0)
    r = client.post("/v1/runs", content=PLATE.read_bytes(), headers={"Content-Type": "application/toml"})
    assert r.status_code == 202, r.text
    run_id = r.json()["id"]
    assert executor.reached.wait(240), "the run never reached the held step"
    try:
        # --- while the run goes on: steps 1..HOLD_AT from progress.json ---
        index = client.get(f"/v1/runs/{run_id}/fields").json()
        assert index["state"] == "running" and index["source"] == "progress.json"
        assert index["steps"] == list(range(1, HOLD_AT + 1)) and index["steps_done"] == HOLD_AT
        # the acoustic-tensor lists of the step records are fields too
        assert index["fields"] == ["F", "P", "acoustic_angle_deg", "acoustic_indicator", "sigma"]
        live = client.get(f"/v1/runs/{run_id}/fields/{HOLD_AT}").json()
        assert live["source"] == "progress.json" and len(live["fields"]["P"]) == 288
        assert client.get(f"/v1/runs/{run_id}/fields/{HOLD_AT + 1}").status_code == 404
        X_live = np.array(live["gauss_points"])
        # the coordinates computed from the scene against the closed form (sums of binary fractions
        # of √0.6: a few ulp of 0.1 m)
        np.testing.assert_allclose(X_live, _plate_gauss_points(), rtol=0, atol=1e-16)
        live_csv = list(csv.DictReader(io.StringIO(client.get(f"/v1/runs/{run_id}/fields/{HOLD_AT}?format=csv").text)))
        assert len(live_csv) == 288 and list(live_csv[0])[:4] == ["gauss_point", "x_m", "y_m", "P_0_0"]
        assert [float(row["x_m"]) for row in live_csv] == X_live[:, 0].tolist()
        curve = client.get(f"/v1/runs/{run_id}/curve").json()
        assert curve["state"] == "running" and [p["step"] for p in curve["points"]] == list(range(1, HOLD_AT + 1))
        listed = {f["path"] for f in client.get(f"/v1/runs/{run_id}/files").json()["data"]}
        assert {"progress.json", "paraview/macro-00001.vtu"} <= listed and "results.json" not in listed
        # the mesh built from the scene, the Newton history from progress.json
        mesh_live = client.get(f"/v1/runs/{run_id}/mesh").json()
        assert mesh_live["source"] == "scene" and mesh_live["element"] == "Q8"
        assert len(mesh_live["cells"]) == 32 and len(mesh_live["nodes"]) == 9 * 5 + 4 * 9 + 5 * 8
        assert mesh_live["gauss_points"] == live["gauss_points"]
        newton_live = client.get(f"/v1/runs/{run_id}/newton").json()
        assert newton_live["source"] == "progress.json" and newton_live["state"] == "running"
        assert [s["step"] for s in newton_live["steps"]] == list(range(1, HOLD_AT + 1))
        assert [s["newton_iterations"] for s in newton_live["steps"]] == [p["newton_iterations"] for p in curve["points"]]
        assert all(len(s["residuals"]) == len(s["du_norms"]) == s["newton_iterations"] for s in newton_live["steps"])
    finally:
        executor.release.set()
    run = wait_for_state(client, run_id, {"completed", "failed", "stopped"}, timeout_s=240)
    assert run["state"] == "completed", run["error"]

    # --- after the end: results.json; the live answer was the same step record ---
    done = client.get(f"/v1/runs/{run_id}/fields/{HOLD_AT}").json()
    assert done["source"] == "results.json" and done["fields"] == live["fields"]
    assert done["gauss_points"] == live["gauss_points"]  # the driver's own mesh.gauss_points, bit for bit
    results = client.get(f"/v1/runs/{run_id}/files/results.json")
    assert results.headers["content-type"] == "application/json"
    assert results.json()["mesh"]["gauss_points"] == live["gauss_points"]
    mesh_done = client.get(f"/v1/runs/{run_id}/mesh").json()
    assert mesh_done["source"] == "results.json"
    assert {k: mesh_done[k] for k in ("nodes", "cells", "gauss_points", "element")} == {
        k: mesh_live[k] for k in ("nodes", "cells", "gauss_points", "element")}
    records = results.json()["steps"]
    newton_done = client.get(f"/v1/runs/{run_id}/newton").json()
    assert newton_done["steps"][:HOLD_AT] == newton_live["steps"]
    assert [s["residuals"] for s in newton_done["steps"]] == [r["residuals"] for r in records]

    # --- the file list, downloads and the summary's URLs ---
    files = client.get(f"/v1/runs/{run_id}/files").json()
    by_path = {f["path"]: f for f in files["data"]}
    assert files["count"] == len(by_path) and {"manifest.json", "results.json", "figures/newton.png"} <= set(by_path)
    assert by_path["figures/newton.png"]["content_type"] == "image/png"
    assert by_path["paraview/macro.pvd"]["content_type"] == "application/xml"
    out_dir = Path(client.app.state.settings.runs_dir) / run_id
    for f in files["data"]:
        assert f["size"] == (out_dir / f["path"]).stat().st_size
    png = client.get(by_path["figures/newton.png"]["url"])
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.content == (out_dir / "figures/newton.png").read_bytes()
    summary = run["summary"]
    assert len(summary["paraview_urls"]) == len(summary["paraview"]) >= 2
    for url in summary["paraview_urls"]:
        pvd = client.get(url)
        assert pvd.status_code == 200 and pvd.headers["content-type"] == "application/xml"
        assert pvd.headers["content-disposition"].startswith("attachment")
        # every VTU the series names is listed beside it (ParaView opens them relative to the .pvd)
        for name in __import__("re").findall(r'file="([^"]+)"', pvd.text):
            assert f"paraview/{name}" in by_path, name
    assert summary["figures_urls"] == [f"/v1/runs/{run_id}/files/{Path(p).relative_to(out_dir).as_posix()}"
                                       for p in summary["figures"]]

    # --- the archive: every listed file, bytes equal to the folder's ---
    z = client.get(files["archive_url"])
    assert z.status_code == 200 and z.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(z.content)) as zf:
        assert zf.testzip() is None
        names = zf.namelist()
        assert names == [f"{run_id}/{p}" for p in by_path]
        for p in ("results.json", "paraview/macro-00003.vtu", "figures/newton.png"):
            assert zf.read(f"{run_id}/{p}") == (out_dir / p).read_bytes()


def test_paths_outside_the_listed_files_are_refused(make_client, tmp_path: Path) -> None:
    client = make_client(SlowExecutor(steps=2, delay_s=0.01))
    run_id = client.post("/v1/runs", content=PLATE.read_bytes(), headers={"Content-Type": "application/toml"}).json()["id"]
    wait_for_state(client, run_id, {"completed"})
    out_dir = Path(client.app.state.settings.runs_dir) / run_id
    secret = tmp_path / "secret.txt"
    secret.write_text("not for clients")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "x.json").write_text("{}")
    (out_dir / "store" / "objects").mkdir(parents=True)
    (out_dir / "store" / "objects" / "ab").write_bytes(b"snapshot")
    (out_dir / ".results.json.tmp").write_text("partial")
    os.symlink(secret, out_dir / "link.txt")
    os.symlink(outside, out_dir / "linkdir")
    (out_dir / "figures").mkdir()
    (out_dir / "figures" / "a.png").write_bytes(b"\x89PNG")

    listed = [f["path"] for f in client.get(f"/v1/runs/{run_id}/files").json()["data"]]
    assert listed == ["checkpoint.json", "results.json", "figures/a.png"]
    assert client.get(f"/v1/runs/{run_id}/files/figures/a.png").headers["content-type"] == "image/png"

    refused = {  # raw paths (httpx would fold '..' away; percent-encoded dots reach the server)
        "%2e%2e/%2e%2e/runs.sqlite3": 422,
        "figures/%2e%2e/results.json": 422,
        "%2Fetc%2Fpasswd": 422,
        "/etc/passwd": 422,
        ".results.json.tmp": 422,
        "store/objects/ab": 404,
        "é" * 200: 404,  # 200 characters, 400 bytes: no such name on the file system
        "figures%5c..%5cresults.json": 422,
        "0" * 256: 422,
        "link.txt": 404,
        "linkdir/x.json": 404,
        "figures": 404,
        "nope.json": 404,
    }
    for path, code in refused.items():
        r = client.get(f"/v1/runs/{run_id}/files/{path}")
        assert r.status_code == code, (path, r.status_code, r.text)
        detail = r.json()["detail"]
        if code == 422:
            assert detail[0]["loc"] == "path.path" and detail[0]["msg"], path
        else:
            assert isinstance(detail, str) and detail, path
    assert client.get("/v1/runs/nope/files").status_code == 404
    assert client.get("/v1/runs/nope/files/results.json").status_code == 404
    with zipfile.ZipFile(io.BytesIO(client.get(f"/v1/runs/{run_id}/archive.zip").content)) as zf:
        assert zf.namelist() == [f"{run_id}/{p}" for p in listed]
    assert json.loads(client.get(f"/v1/runs/{run_id}/files/results.json").content)["steps"][-1]["step"] == 2
