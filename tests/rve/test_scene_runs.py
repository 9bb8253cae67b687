"""The pure-DEM scene runners of femdem_rve.runs, called directly (as the entry points are)."""
from __future__ import annotations

import json
import subprocess
import sys
import threading
import tomllib
from pathlib import Path

import meshio
import numpy as np
import pytest

from femdem_protocol.runs import RunCancelled
from femdem_protocol.scene import parse_scene
from femdem_rve.runs.rve import run_rve_scene

ROOT = Path(__file__).resolve().parents[2]


def _strain_path_scene(increments: int = 3):
    d = tomllib.loads((ROOT / "scenes" / "biaxial-dem.toml").read_text(encoding="utf-8"))
    d["name"] = "strain-path-small"
    d["material"]["n_grains"] = 40
    d["loading"] = {"type": "strain-path", "F": [[1.0, 0.0, 0.0, 0.996], [1.002, 0.0, 0.0, 0.994]],
                    "increments": increments}
    d["output"] = {"vtk": True, "figures": False}
    return parse_scene(d, "strain path")


def test_strain_path_run_writes_the_prescribed_path_and_its_files(tmp_path):
    """The curve's strains are the prescribed F's, exactly; F, P, converged per increment; VTU at start and end."""
    events = []
    summary = run_rve_scene(_strain_path_scene(), tmp_path, on_event=events.append, cancel=threading.Event(),
                            base_dir=ROOT)
    doc = json.loads((tmp_path / "results.json").read_text())
    F = np.asarray(doc["F"])
    assert F.shape == (6, 2, 2) and len(doc["P"]) == 6 and len(doc["converged"]) == 6
    assert np.allclose(F[2], [[1.0, 0.0], [0.0, 0.996]], rtol=0, atol=1e-15)
    assert np.allclose(F[5], [[1.002, 0.0], [0.0, 0.994]], rtol=0, atol=1e-15)
    assert doc["curve"]["axial_strain"] == [float(-(f[1, 1] - 1.0)) for f in F]
    assert doc["curve"]["volumetric_strain"] == [float(1.0 - np.linalg.det(f)) for f in F]
    assert [e["step"] for e in events if e["type"] == "step"] == list(range(1, 7))
    assert summary["kind"] == "dem" and summary["dem_steps"] > 0 and "figures" not in summary
    assert (tmp_path / "rve-initial.snapshot").stat().st_size > 0
    discs = meshio.read(tmp_path / "paraview" / "discs-final.vtu")
    assert len(discs.points) == 40 and np.all(discs.point_data["radius"] > 0)
    assert (tmp_path / "paraview" / "contacts.pvd").read_text().count("<DataSet") == 2


def test_cancelled_strain_path_stops_after_the_increment(tmp_path):
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(RunCancelled, match="after increment 1$"):
        run_rve_scene(_strain_path_scene(), tmp_path, on_event=None, cancel=cancel, base_dir=ROOT)
    assert not (tmp_path / "results.json").exists()


def test_the_worker_never_loads_the_scene_runs():
    """femdem_rve.runs needs meshio and matplotlib (the ``runs`` extra); the worker and its job path do not."""
    code = ("import sys, femdem_rve.worker, femdem_rve.worker.kinds, femdem_rve.job\n"
            "print(sorted(m for m in ('meshio', 'matplotlib', 'femdem_rve.runs', 'femdem_macro') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
