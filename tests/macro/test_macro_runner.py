"""The runner on an analytic-material scene: outputs, manifest, cancel and bit-exact resume; pure-DEM
scenes handed to the scene runners registered by the DEM package."""
from __future__ import annotations

import json
import threading
import tomllib
from pathlib import Path

import meshio
import pytest

from femdem_protocol.runs import RunCancelled
from femdem_protocol.scene import load_scene
from femdem_macro.runner import execute

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenes" / "elastic-plate-neo-hookean.toml"


def test_run_writes_results_manifest_paraview_and_figures(tmp_path):
    scene = load_scene(SCENE)
    events = []
    summary = execute(scene, tmp_path, on_event=events.append, workers=0, scene_path=SCENE)
    assert summary["completed"]
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["status"] == "completed" and manifest["scene_hash"] and manifest["scene_text"]
    assert manifest["versions"]["packages"]["numpy"]
    results = json.loads((tmp_path / "results.json").read_text())
    assert len(results["curve"]["axial_strain"]) == len(results["steps"]) + 1
    # the top moves down by 0.02 m of 0.1 m: 20 % axial strain, exactly (prescribed)
    assert results["curve"]["axial_strain"][-1] == pytest.approx(0.2, abs=1e-12)
    pvd = (tmp_path / "paraview" / "macro.pvd").read_text()
    assert pvd.count("<DataSet") == len(results["steps"])
    m = meshio.read(tmp_path / "paraview" / f"macro-{len(results['steps']):05d}.vtu")
    assert {"F", "P", "sigma", "volumetric_strain_contraction_positive", "acoustic_indicator"} <= set(m.cell_data)
    assert "displacement" in m.point_data
    assert (tmp_path / "figures" / "curve-stress-strain.png").stat().st_size > 1000
    assert [e["step"] for e in events if e["type"] == "step"] == [s["step"] for s in results["steps"]]


def test_cancel_then_resume_is_bit_exact(tmp_path):
    scene = load_scene(SCENE)
    full = tmp_path / "full"
    execute(scene, full, workers=0)
    part = tmp_path / "part"
    cancel = threading.Event()

    def stop_at_3(ev):
        if ev["type"] == "step" and ev["step"] == 3:
            cancel.set()

    with pytest.raises(RunCancelled):
        execute(scene, part, on_event=stop_at_3, cancel=cancel, workers=0)
    assert json.loads((part / "manifest.json").read_text())["status"] == "cancelled"
    summary = execute(scene, part, workers=0, resume=True)
    assert summary["resumed_from_step"] == 3
    a = json.loads((full / "results.json").read_text())
    b = json.loads((part / "results.json").read_text())
    assert a["curve"] == b["curve"]
    assert [s["gauss"] for s in a["steps"]] == [s["gauss"] for s in b["steps"]]
    assert [s["residuals"] for s in a["steps"]] == [s["residuals"] for s in b["steps"]]


def _raise_at_step_3(from_interrupt: bool):
    def on_event(ev):
        if ev["type"] == "step" and ev["step"] == 3:
            if not from_interrupt:
                raise SystemError("a kernel's own error")
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt as ki:  # as CPython reports a SIGINT inside a numba dispatcher's call
                raise SystemError("<numba dispatcher> returned a result with an exception set") from ki

    return on_event


def test_a_ctrl_c_inside_a_kernel_reads_interrupted_and_resumes(tmp_path):
    """A SIGINT that arrives while a numba kernel runs reaches Python as the dispatcher's SystemError
    caused by the KeyboardInterrupt: the run reads 'interrupted' (not 'failed'), the caller gets the
    KeyboardInterrupt, and the run resumes from its last committed step; a SystemError of its own is
    'failed'."""
    scene = load_scene(SCENE)
    part = tmp_path / "part"
    with pytest.raises(KeyboardInterrupt):
        execute(scene, part, on_event=_raise_at_step_3(True), workers=0)
    assert json.loads((part / "manifest.json").read_text())["status"] == "interrupted"
    assert execute(scene, part, workers=0, resume=True)["resumed_from_step"] == 3
    failed = tmp_path / "failed"
    with pytest.raises(SystemError):
        execute(scene, failed, on_event=_raise_at_step_3(False), workers=0)
    manifest = json.loads((failed / "manifest.json").read_text())
    assert manifest["status"] == "failed" and "a kernel's own error" in manifest["error"]


def test_chosen_gauss_points_rve_written_as_vtk(tmp_path):
    from femdem_studies.reproduce.biaxial import scene_variant

    scene = scene_variant(ROOT / "scenes" / "demo-two-scale.toml",
                          {"material.n_grains": 40, "macro.displacements.2.uy": -0.0004,
                           "solver.macro.initial_increment": 0.5, "solver.macro.max_increment": 0.5,
                           "output.rve_gauss_points": [0, 5], "output.figures": False})
    summary = execute(scene, tmp_path, workers=0)
    assert summary["completed"]
    for g in (0, 5):
        pvd = (tmp_path / "paraview" / f"rve-gp{g}-contacts.pvd").read_text()
        assert pvd.count("<DataSet") == summary["steps"]
        m = meshio.read(tmp_path / "paraview" / f"rve-gp{g}" / f"discs-{summary['steps']:05d}.vtu")
        assert len(m.points) == 40 and "radius" in m.point_data


def test_unknown_gauss_point_is_refused(tmp_path):
    from femdem_studies.reproduce.biaxial import scene_variant

    scene = scene_variant(ROOT / "scenes" / "demo-two-scale.toml", {"output.rve_gauss_points": [16]})
    with pytest.raises(ValueError, match=r"output.rve_gauss_points: \[16\] do not exist"):
        execute(scene, tmp_path, workers=0)


@pytest.mark.parametrize("loading, module", [("biaxial", "femdem_rve.runs.rve"),
                                             ("strain-path", "femdem_rve.runs.rve"),
                                             ("uniaxial-platen", "femdem_rve.runs.specimen")])
def test_pure_dem_scenes_are_run_by_the_registered_scene_runner(loading, module):
    """Every pure-DEM loading type has its runner under femdem.scene_runners, from the DEM package."""
    from femdem_macro.runner import scene_runner
    from femdem_protocol.scene import parse_scene

    d = tomllib.loads((ROOT / "scenes" / "biaxial-dem.toml").read_text(encoding="utf-8"))
    if loading == "strain-path":
        d["loading"] = {"type": "strain-path", "F": [[1.0, 0.0, 0.0, 0.99]]}
    elif loading == "uniaxial-platen":
        d = tomllib.loads((ROOT / "scenes" / "concrete-compression.toml").read_text(encoding="utf-8"))
    runner = scene_runner(parse_scene(d, loading))
    assert runner.__module__ == module


def test_missing_scene_runner_names_the_package_to_install(monkeypatch, tmp_path):
    """Without a package that registers DEM runners, a DEM scene fails before it runs, naming femdem-rve."""
    import femdem_macro.runner as runner_module
    from femdem_macro.runner import MissingSceneRunner
    from importlib.metadata import entry_points

    nothing = entry_points(group="femdem.no-such-group")
    monkeypatch.setattr(runner_module, "entry_points", lambda **kw: nothing)
    scene = load_scene(ROOT / "scenes" / "biaxial-dem.toml")
    with pytest.raises(MissingSceneRunner, match=r"loading.type = 'biaxial': install the package femdem-rve"):
        execute(scene, tmp_path, workers=0)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["status"] == "failed" and "femdem-rve" in manifest["error"]
