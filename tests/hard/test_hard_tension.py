"""Cases 4 and 5: loss of contacts in tension and a bond-breaking avalanche (reduced size).

Each test runs the case of :mod:`femdem_macro.hard.tension` (the same code as ``femdem bench
hard``) and asserts its checks, plus the measured figures with stated tolerances.
"""
import numpy as np

from femdem_macro.hard.tension import (case_avalanche_macro, case_avalanche_rve, case_tension_macro,
                                       case_tension_rve)

from hard_helpers import assert_checks


def test_cohesionless_rve_pulled_apart_reports_zero_stress_and_nonconvergence():
    res = case_tension_rve(quick=True)
    assert_checks(res)
    m = res["margins"]
    # a dense packing at p0 = 1e5 Pa with kn = 1e7 N/m/m: overlaps ~ p0 d / kn ~ 1.5e-5 m ~ 1 % of d
    assert 0.004 <= m["strain_at_contact_loss"] <= 0.05
    assert m["max_abs_sigma_without_contacts_Pa"] == 0.0
    assert all(u == 1.0 for u in m["unbalanced_without_contacts"])  # the "no contact" signal


def test_rve_material_without_contacts_cuts_the_macro_step_with_a_reason():
    res = case_tension_macro(quick=True)
    assert_checks(res)
    assert "without contacts" in res["margins"]["direct_reason"]
    assert res["margins"]["strain_at_stop"] < 0.024


def test_bond_avalanche_reports_nonconvergence_at_the_rve():
    res = case_avalanche_rve(quick=True)
    assert_checks(res)
    m = res["margins"]
    assert m["drop_Pa"] > 0.99 * m["peak_sxx_Pa"]  # snap-back: the whole tensile stress is lost
    assert m["bonds_broken_in_avalanche"] >= 4
    assert np.all(np.isfinite(m["sxx_Pa"]))


def test_bond_avalanche_cuts_the_macro_step_and_the_run_continues():
    res = case_avalanche_macro(quick=True)
    assert_checks(res)
    tight = res["margins"]["tight"]
    assert tight["converged_steps"] >= 4 and tight["t_stop"] <= 0.6  # stops at the peak (1 % strain at t = 0.5)
    assert max(res["margins"]["ample"]["sxx_Pa"]) > 1e5
