"""Case 3: unloading and reloading mid-test at the DEM element level (shear cycles on one RVE)."""
from femdem_macro.hard.unloading import case_unloading

from hard_helpers import assert_checks


def test_unloading_is_stiffer_and_cycles_shake_down():
    res = case_unloading(quick=True)
    assert_checks(res)
    m = res["margins"]
    assert m["ratio"] > 1.5
    assert m["top_drifts_Pa"][-1] < 0.02 * m["cycle_range_Pa"]  # ratcheting per cycle < 2 % of the range
