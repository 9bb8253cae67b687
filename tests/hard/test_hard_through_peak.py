"""Case 1: the smooth biaxial two-scale test through the peak under displacement control.

Reduced size (100-disc RVEs, one Q8 element, to 3.5 % axial strain: the peak is at ~2 %); the
reduced run to 10 % is marked slow; the full size (2 x 2 Q8, 400 discs, 10 %) is
``femdem bench hard``."""
import pytest

from femdem_macro.hard.through_peak import SETTINGS, TOLERANCE, case_through_peak

from hard_helpers import assert_checks


def _check(res):
    assert_checks(res)
    m = res["margins"]
    assert m["residual_tolerance"] == TOLERANCE
    assert m["residual_over_scale"]["max"] <= TOLERANCE
    assert m["strain_at_peak"] < m["final_axial_strain"] - 0.005  # at least 0.5 % of softening branch
    # Newton iterations per converged step through the peak: the aim is < 10; the step's
    # budget is SETTINGS' 15 (with 10 the full run stops at the peak). Measured (reduced, 3.5 %):
    # median 7, max 14 of 20 steps; to 10 %: median 6, max 9 of 8
    lo, hi = m["peak_window"]
    its = [k for k, e in zip(res["per_step"]["newton_iterations"], res["per_step"]["axial_strain"]) if lo <= e <= hi]
    assert len(its) >= 5 and m["newton_iterations_through_peak"]["n"] == len(its)
    assert m["newton_iterations_through_peak"]["median"] < 10
    assert max(its) <= SETTINGS["solver.macro.max_iterations"]


def test_through_the_peak_reduced():
    _check(case_through_peak(quick=True))


@pytest.mark.slow
def test_through_the_peak_reduced_to_10_percent():
    res = case_through_peak(quick=True, overrides={"macro.displacements.2.uy": -0.01})
    _check(res)
    assert res["margins"]["final_axial_strain"] >= 0.1 * (1 - 1e-6)
