"""Cohesive two-scale scene: the broken-bond fraction per Gauss point in results.json, the VTU files
and the figures, checked against an independent count of the bonds in the stored RVE snapshots."""
from __future__ import annotations

import json
from pathlib import Path

import meshio
import numpy as np
import pytest

from femdem_protocol.keys import snapshot_key
from femdem_protocol.scene import parse_scene
from femdem_protocol.store import open_store
from femdem_macro.runner import execute
from femdem_macro.rve_setup import run_id_of

from reduced_scenes import one_element_demo

ROOT = Path(__file__).resolve().parents[2]


def cohesive_scene():
    """The demo reduced to one Q4 element (4 Gauss points, 100-disc RVEs of their own seeds) with bonds
    (c = t = 100 kPa, at p0 = 100 kPa) compressed to 1.5 % in 3 steps: the bonds start breaking in step 2."""
    d = one_element_demo("cohesive-small", uy=-0.0015, increment=1 / 3, bond_strength=1.0e5,
                         output={"figures": True, "vtk": True, "acoustic_tensor": False})
    return parse_scene(d, "cohesive test scene")


def _bond_counts(store, key: str) -> int:
    from femdem_rve.snapshot import decode

    return int(np.count_nonzero(decode(store.get(key)).bonded))


@pytest.fixture(scope="module")
def cohesive_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cohesive") / "run"
    url = f"local:{out.parent / 'store'}"
    run = run_id_of(out)
    counted: dict[int, list[int]] = {}
    store = open_store(url)

    def on_event(ev):  # after each commit: count the intact bonds in the committed snapshots ourselves
        if ev["type"] == "step":
            ptr = store.get_committed(run)
            counted[ev["step"]] = [_bond_counts(store, ptr.pointers[g]) for g in sorted(ptr.pointers)]

    summary = execute(cohesive_scene(), out, workers=0, store_url=url, on_event=on_event)
    initial = [_bond_counts(store, snapshot_key(run, g, 0, "init")) for g in range(4)]
    store.close()
    return out, summary, counted, initial


def test_broken_bond_fraction_matches_the_snapshots(cohesive_run):
    out, summary, counted, initial = cohesive_run
    assert summary["completed"] and summary["steps"] == 3
    steps = json.loads((out / "results.json").read_text())["steps"]
    assert min(initial) > 100  # ~2 bonds per disc: the prepared packings are bonded
    prev = np.zeros(4)
    for s in steps:
        frac = np.asarray(s["broken_bond_fraction"])
        assert frac.shape == (4,) and np.all((frac >= 0.0) & (frac <= 1.0))
        assert s["bonds_initial"] == initial, "bonds of the prepared RVE, as counted in the init snapshot"
        assert s["bonds_intact"] == counted[s["step"]], "intact bonds, as counted in the committed snapshot"
        expect = 1.0 - np.asarray(counted[s["step"]]) / np.asarray(initial)
        np.testing.assert_allclose(frac, expect, rtol=0, atol=1e-15)
        assert np.all(frac >= prev), "a broken bond never forms again"
        prev = frac
    # step 0 is the prepared RVE: bonds_initial == its count, i.e. fraction 0; then it grows
    assert max(steps[-1]["broken_bond_fraction"]) > 0.02, "bonds break by 1.5 % axial strain"
    assert np.all(np.asarray(steps[-1]["broken_bond_fraction"]) > np.asarray(steps[0]["broken_bond_fraction"]))


def test_broken_bond_fraction_in_vtu_and_figure(cohesive_run):
    out, summary, _, _ = cohesive_run
    steps = json.loads((out / "results.json").read_text())["steps"]
    last = steps[-1]
    g = meshio.read(out / "paraview" / f"gauss-{last['step']:05d}.vtu")
    np.testing.assert_array_equal(g.point_data["broken_bond_fraction"], last["broken_bond_fraction"])
    np.testing.assert_array_equal(g.point_data["bonds_intact"], last["bonds_intact"])
    m = meshio.read(out / "paraview" / f"macro-{last['step']:05d}.vtu")
    # one element: its value is the mean over its 4 Gauss points
    assert m.cell_data["broken_bond_fraction"][0][0] == pytest.approx(np.mean(last["broken_bond_fraction"]),
                                                                      rel=1e-14)
    assert (out / "figures" / "broken-bonds.png").stat().st_size > 5000
    assert str(out / "figures" / "broken-bonds.png") in summary["figures"]


def test_no_bond_fields_without_bonds(tmp_path):
    """A frictional (bond-free) RVE reports no bond counts: nothing is written that is not simulated."""
    from femdem_rve.from_scene import params_from_scene, prepare_from_scene
    from femdem_rve.job import run_job
    from femdem_rve.snapshot import encode

    scene = cohesive_scene().model_copy(update={"physics": cohesive_scene().physics.model_copy(update={"bonds": False})})
    scene = scene.model_copy(update={"material": scene.material.model_copy(update={"n_grains": 40})})
    state, _ = prepare_from_scene(scene, seed_offset=0, base_dir=ROOT)
    params = params_from_scene(scene)
    _, _, info = run_job(encode(state), np.diag([0.0, -1e-3]), params, snapshot_out=False)
    assert "bonds_initial" not in info and "bonds_intact" not in info
