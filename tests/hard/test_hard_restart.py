"""Case 10: a two-scale run with the RVE material, cancelled after step k and resumed, equals the
uninterrupted run bit for bit (runner.execute, workers=0)."""
from femdem_studies.hard.restart import case_restart

from hard_helpers import assert_checks


def test_rve_run_resumed_from_snapshots_is_bit_identical():
    res = case_restart(quick=True)
    assert_checks(res)
    assert res["margins"]["resumed_from_step"] == res["margins"]["stopped_after"] == 1
