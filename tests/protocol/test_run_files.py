"""Atomic run files and ParaView series (femdem_protocol.run_files, femdem_protocol.paraview)."""
from __future__ import annotations

import json

import meshio
import numpy as np
import pytest

from femdem_protocol.paraview import PvdSeries, write_vtu_atomic
from femdem_protocol.run_files import write_json_atomic


def test_json_that_cannot_be_written_leaves_the_previous_file(tmp_path):
    path = tmp_path / "results.json"
    write_json_atomic(path, {"curve": [1.0, np.float64(2.5)], "n": np.int64(3)})
    assert json.loads(path.read_text()) == {"curve": [1.0, 2.5], "n": 3}
    with pytest.raises(ValueError):
        write_json_atomic(path, {"curve": [float("nan")]})
    assert json.loads(path.read_text())["n"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.json"]  # no temporary file left


def test_vtu_written_atomically_and_indexed_by_the_series(tmp_path):
    mesh = meshio.Mesh(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), [("vertex", np.array([[0], [1]]))],
                       point_data={"radius": np.array([0.1, 0.2])})
    series = PvdSeries(tmp_path / "discs.pvd")
    for k, t in enumerate((0.0, 0.5)):
        series.add(t, write_vtu_atomic(mesh, tmp_path / f"discs-{k}.vtu"))
    series.add(0.75, tmp_path / "discs-1.vtu")   # a later entry for the same file replaces the earlier
    assert np.allclose(meshio.read(tmp_path / "discs-1.vtu").point_data["radius"], [0.1, 0.2])
    again = PvdSeries(tmp_path / "discs.pvd", resume=True)
    assert again.entries == [(0.0, "discs-0.vtu"), (0.75, "discs-1.vtu")]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
