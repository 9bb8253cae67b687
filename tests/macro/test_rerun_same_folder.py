"""A fresh (not resumed) two-scale run into a results folder that holds an earlier run: with the
folder's own store the earlier run's snapshots are replaced and the run gives the same results; in
a shared store given by URL the earlier run is left alone and the new one refused, naming it."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from femdem_studies.reproduce.biaxial import scene_variant
from femdem_macro.rve_setup import run_id_of
from femdem_macro.runner import execute
from femdem_protocol.store import open_store

ROOT = Path(__file__).resolve().parents[2]


def _scene():
    return scene_variant(ROOT / "scenes" / "demo-two-scale.toml",
                         {"material.n_grains": 40, "macro.displacements.2.uy": -0.0006,
                          "solver.macro.initial_increment": 1 / 3, "solver.macro.max_increment": 1 / 3,
                          "output.figures": False, "output.vtk": False})


def _results(out: Path) -> tuple:
    r = json.loads((out / "results.json").read_text())
    return r["curve"], [s["gauss"] for s in r["steps"]]


def test_fresh_run_into_a_used_folder_replaces_the_earlier_run(tmp_path):
    out = tmp_path / "run"
    scene = _scene()
    assert execute(scene, out, workers=0)["steps"] == 3
    first = _results(out)
    events = []
    assert execute(scene, out, workers=0, on_event=events.append)["steps"] == 3
    assert _results(out) == first
    assert any("deleted the earlier run's" in e.get("message", "") for e in events)
    store = open_store(f"local:{out / 'store'}")
    try:
        assert store.get_committed(run_id_of(out)).step == 3
    finally:
        store.close()


def test_fresh_run_into_a_shared_store_holding_the_run_id_is_refused(tmp_path):
    url = f"local:{tmp_path / 'shared-store'}"
    scene = _scene()
    execute(scene, tmp_path / "a" / "run", workers=0, store_url=url)
    with pytest.raises(RuntimeError, match="already holds run 'run'"):
        execute(scene, tmp_path / "b" / "run", workers=0, store_url=url)
    store = open_store(url)
    try:
        assert store.get_committed("run").step == 3  # the earlier run is untouched
    finally:
        store.close()
