"""``femdem bench accuracy`` in its tiny version: real runs of the pure DEM and two-scale cases,
the reference's own error is zero, every error is finite, the Pareto front is non-dominated, and
the JSON, figure and table are written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from femdem_studies.accuracy.pareto import dominates
from femdem_studies.bench.accuracy import run_accuracy_bench

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("accuracy")
    mp = pytest.MonkeyPatch()
    mp.chdir(ROOT)
    try:
        yield run_accuracy_bench("tiny", out_root=tmp / "out", results_dir=tmp / "results"), tmp
    finally:
        mp.undo()


def test_every_run_completes_and_the_reference_has_zero_error(study) -> None:
    res, _ = study
    assert set(res["cases"]) == {"dem", "smooth"} and res["ok"]
    for name, case in res["cases"].items():
        ref = next(r for r in case["runs"] if r["id"] == case["reference"])
        assert ref["errors"]["l2_rel"] == 0.0 and ref["errors"]["peak_q_rel"] == 0.0, name
        for r in case["runs"]:
            assert r["completed"], (name, r["id"], r.get("error"))
            for k in ("l2_rel", "peak_q_rel", "final_q_rel"):
                assert math.isfinite(r["errors"][k]), (name, r["id"], k)
            assert r["cost"]["core_s"] > 0 and r["cost"]["dem_steps"] > 0


def test_settings_differ_from_the_reference_and_equal_scenes_run_once(study) -> None:
    res, _ = study
    smooth = {r["id"]: r for r in res["cases"]["smooth"]["runs"]}
    # the base already is 'forward, ε = 2e-5': the sweep's entry is the same run, not a second one
    same = [r for r in smooth.values() if r.get("same_as")]
    assert same and all(r["cost"] == smooth[r["same_as"]]["cost"] for r in same)
    # a different setting gives a different (non-zero) error: the DEM is deterministic but not this insensitive
    cn = smooth["tangent-contact-network"]
    assert cn["errors"]["l2_rel"] > 0.0
    # contact-network: one RVE job per Gauss point and evaluation; forward: 1 + 4 (with a tangent)
    assert cn["cost"]["rve_jobs"] < smooth["base"]["cost"]["rve_jobs"]
    dem = {r["id"]: r for r in res["cases"]["dem"]["runs"]}
    coarse = dem["axial-strain-per-dem-step-4e-07"]
    assert coarse["cost"]["dem_steps"] < dem["base"]["cost"]["dem_steps"] < dem["reference"]["cost"]["dem_steps"]
    assert coarse["inertial_number"] > dem["base"]["inertial_number"] > 0


def test_pareto_front_is_non_dominated(study) -> None:
    res, _ = study
    for case in res["cases"].values():
        ref = next(r for r in case["runs"] if r["id"] == case["reference"])
        pool = [r for r in case["runs"] if r["completed"] and r["scene_hash"] != ref["scene_hash"]]
        for cost in ("wall_s", "core_s"):
            front = case["pareto"][cost]
            assert front
            pts = {r["id"]: (r["cost"][cost], r["errors"]["l2_rel"]) for r in pool}
            for i in front:
                assert not any(dominates(p, pts[i]) for j, p in pts.items() if j != i)
            for j, p in pts.items():  # every point off the front is dominated or a duplicate of one on it
                if j not in front:
                    assert any(dominates(pts[i], p) or pts[i] == p for i in front)


def test_outputs_are_written(study) -> None:
    res, tmp = study
    saved = json.loads(Path(res["results"]).read_text())
    assert saved["size"] == "tiny" and not saved["partial"]
    assert Path(res["figure"]).stat().st_size > 10_000
    text = Path(res["doc"]).read_text()
    assert "### smooth" in text and "contact-network" in text and "| **P** |" in text


def test_a_measurement_is_reused_only_for_the_same_scene(tmp_path: Path) -> None:
    from femdem_studies.bench.accuracy import measure, scene_with

    plate = ROOT / "scenes/elastic-plate-neo-hookean.toml"
    quiet = {"output.vtk": False, "output.figures": False}
    a = measure(scene_with(plate, quiet), tmp_path / "run")
    again = measure(scene_with(plate, quiet), tmp_path / "run")
    other = measure(scene_with(plate, quiet, {"macro.mesh.nx": 2}), tmp_path / "run")
    assert a["completed"] and not a.get("reused")
    assert again.get("reused") and again["curve"] == a["curve"]
    assert not other.get("reused") and other["scene_hash"] != a["scene_hash"] and other["completed"]
