"""The paper's biaxial test, reduced (``femdem reproduce biaxial --quick``): what must hold.

Runs pure DEM (to 2 % axial strain: through its peak) and two-scale smooth and frictional (to
1.4 %, before the peak) on 100-grain RVEs with 2 local worker processes, plus the speed case at
FEMxDEM's settings.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from femdem_macro.reproduce_biaxial import compare_curves, reproduce_biaxial

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("biaxial")
    cwd = os.getcwd()
    os.chdir(ROOT)  # the study reads scenes/ relative to the repository
    try:
        study = reproduce_biaxial(quick=True, out_root=tmp / "runs", workers=2, figures_dir=tmp / "figures",
                                  results_dir=tmp / "results")
    finally:
        os.chdir(cwd)
    print("smooth vs DEM:", study["smooth_vs_dem"])
    for label, run in study["runs"].items():
        print(label, {k: run.get(k) for k in ("wall_time_s", "macro_steps", "newton_iterations",
                                              "wall_time_per_step_s_median", "fe_fraction")})
    return study


def test_every_case_completes_without_nan(study):
    for label, run in study["runs"].items():
        assert run.get("completed", True), (label, run.get("stop"))
    for label, c in study["curves"].items():
        for key in ("axial_strain", "deviatoric_stress", "volumetric_strain"):
            assert np.all(np.isfinite(np.asarray(c[key], dtype=float))), (label, key)


def test_smooth_two_scale_matches_pure_dem_before_the_peak(study):
    # Every Gauss point of the smooth case sees the same F, so its curve is the RVE's own curve.
    # Before the peak the two agree to 1.5 % of the DEM peak (measured: see docs/validation.md);
    # the 1 % over the whole curve is not reached at the peak itself.
    d = study["smooth_vs_dem"]
    assert d["points"] >= 6
    assert d["max_dq_over_peak_prepeak"] < 0.015, d


def test_hardening_and_contractancy_then_dilatancy(study):
    c = study["curves"]["pure DEM"]
    q = np.asarray(c["deviatoric_stress"])
    v = np.asarray(c["volumetric_strain"])
    i = int(np.argmax(q))
    assert q[i] > 2.0 * q[len(q) // 10]            # hardening to a peak
    j = int(np.argmax(v))
    assert v[j] > 0 and v[-1] < v[j]               # contraction first, then dilation


def test_frictional_platen_changes_the_response(study):
    # the reduced runs stop before the peak; the lower, earlier peak is checked on the full run
    fs = study["curves"]["two-scale smooth"]
    ff = study["curves"]["two-scale frictional"]
    assert ff["deviatoric_stress"][-1] != fs["deviatoric_stress"][-1]
    # heterogeneous case: the Gauss points no longer all see the same F
    res = json.loads((Path(study["runs"]["two-scale frictional"]["out"]) / "results.json").read_text())
    F_last = np.asarray(res["steps"][-1]["gauss"]["F"])
    assert np.ptp(F_last[:, 0, 0]) > 1e-5


def test_study_written_with_figures(study):
    assert Path(study["results"]).exists()
    assert all(Path(p).stat().st_size > 1000 for p in study["figures"])
    assert study["runs"]["speed (FEMxDEM settings)"]["wall_time_per_step_s_median"] > 0


def test_compare_curves_on_identical_curves_is_zero():
    c = {"axial_strain": [0.0, 0.01, 0.02], "deviatoric_stress": [0.0, 2.0, 1.0], "volumetric_strain": [0, 1e-3, 0]}
    d = compare_curves(c, c)
    assert d["max_dq_over_peak"] == 0.0 and d["max_dev_abs"] == 0.0
