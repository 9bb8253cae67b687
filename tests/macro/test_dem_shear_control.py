"""``loading.shear`` of a pure-DEM biaxial scene: which shear measure the element test holds at zero."""

from __future__ import annotations

from pathlib import Path

import pytest

from femdem_studies.bench.accuracy import scene_with
from femdem_macro.runner import execute

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("shear", ["stress", "strain"])
def test_biaxial_scene_holds_the_chosen_shear_at_zero(tmp_path: Path, shear: str) -> None:
    # 100 grains to 1 % axial strain at 2e-7 per DEM step (a few seconds). Measured: servo p95 0.57-0.59 %
    # of σ0 in both modes; "strain": |½(F_xy + F_yx)| ≤ 2.2e-16, |σ_xy| up to 4.1 % of σ0; "stress":
    # |σ_xy| ≤ 0.042 % of σ0, shear strain up to 3.1e-4.
    scene = scene_with(ROOT / "scenes/biaxial-dem.toml",
                       {"material.n_grains": 100, "material.d_min": 2e-3, "material.d_max": 8e-3,
                        "loading.axial_strain": 0.01, "loading.strain_per_step": 2e-7, "loading.shear": shear,
                        "output.vtk": False, "output.figures": False})
    summary = execute(scene, tmp_path / shear, workers=0)
    rec = summary["shear"]
    assert rec["control"] == shear
    lateral = summary["lateral_stress_error"]
    assert lateral["p95"] <= lateral["tolerance"] == 0.01  # σ_xx held at σ0 within the scene's servo tolerance
    if shear == "strain":
        assert rec["strain_max"] < 1e-14                    # F_xy = F_yx = 0 up to rounding of F = h h0⁻¹
        assert rec["stress_max_over_sigma0"] > 1e-3         # the shear stress is left free
    else:
        assert rec["stress_max_over_sigma0"] < 0.01         # σ_xy held at zero within 1 % of σ0
        assert rec["strain_max"] > 1e-5                     # and the cell shears
