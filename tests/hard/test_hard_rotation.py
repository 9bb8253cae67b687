"""Case 7: a prestressed specimen rotated rigidly by 90° (analytic neo-Hooke and RVE material)."""
from femdem_studies.hard.rotation import case_rotation

from hard_helpers import assert_checks


def test_prestressed_rigid_rotation_rotates_stress_without_spurious_work():
    res = case_rotation(quick=True)
    assert_checks(res)
    assert res["margins"]["rve_steps"] == 10
