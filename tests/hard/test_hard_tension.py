"""Cases 4 and 5: loss of contacts in tension and a bond-breaking avalanche (reduced size).

Each test runs the case of :mod:`femdem_studies.hard.tension` (the same code as ``femdem bench
hard``) and asserts its checks, plus the measured figures with stated tolerances.
"""
import numpy as np
import pytest

from femdem_studies.hard.tension import (case_avalanche_macro, case_avalanche_rve, case_tension_macro,
                                       case_tension_rve)

from hard_helpers import assert_checks, checks


def _without(res, chaotic):
    """``assert_checks`` of ``res`` but for the checks named in ``chaotic`` (judged by the caller)."""
    failed = [k for k, v in checks(res).items() if not v and k not in chaotic]
    assert not failed, (res["case"], failed, res["margins"])


def test_cohesionless_rve_pulled_apart_reports_zero_stress_and_nonconvergence():
    """The case's exact properties (contacts lost, zero stress and tangent without contacts,
    non-convergence reported, no NaN); contact loss between 0.4 % and 5 % of isotropic strain
    (1.4-2.0 % over packing seeds 3-8).  The case's 'loaded_increments_converge' (the first three
    increments within 5000 DEM steps) is a realization's luck, not a property: the third increment
    needs 2000-3200 steps or more than 5000 (seeds 5 and 7 of 3-8); the first two converge in every
    realization measured (1300-2300 steps) and are checked on the case's packing instead."""
    import femdem_studies.hard.tension as te

    res = case_tension_rve(quick=True)
    _without(res, ("loaded_increments_converge",))
    m = res["margins"]
    # a dense packing at p0 = 1e5 Pa with kn = 1e7 N/m/m: overlaps ~ p0 d / kn ~ 1.5e-5 m ~ 1 % of d
    assert 0.004 <= m["strain_at_contact_loss"] <= 0.05
    assert m["max_abs_sigma_without_contacts_Pa"] == 0.0
    assert all(u == 1.0 for u in m["unbalanced_without_contacts"])  # the "no contact" signal
    p = te.base_params(max_steps=5_000)
    rows, _ = te._pull(te.tiny_packing(40, p), p, 2e-3 * np.eye(2), 2)
    assert [r["converged"] for r in rows] == [True, True] and all(r["n_contacts"] > 0 for r in rows)


def test_rve_material_without_contacts_cuts_the_macro_step_with_a_reason():
    res = case_tension_macro(quick=True)
    assert_checks(res)
    assert "without contacts" in res["margins"]["direct_reason"]
    assert res["margins"]["strain_at_stop"] < 0.024


LATTICE_SEEDS = (1, 2, 3, 4, 5)
K = 4.0
# reference (jitter seeds 1-5 of the bonded lattice, AMD EPYC host; mean +- sample std per seed):
# stress drop of the avalanche increment / peak 0.878 +- 0.140 (1.000, 0.912, 1.000, 0.806, 0.673),
# bonds broken in it 9.0 +- 2.9 (10, 9, 11, 11, 4)
REF_DROP = (0.878, 0.140)
REF_BROKEN = (9.0, 2.9)


def _with_lattice_seed(seed, monkeypatch):
    import femdem_studies.hard.common as common
    import femdem_studies.hard.tension as te

    lattice = common.bonded_lattice
    monkeypatch.setattr(te, "bonded_lattice", lambda params, **kw: lattice(params, **{**kw, "seed": seed}))


def test_bond_avalanche_reports_nonconvergence_at_the_rve(monkeypatch):
    """The lattice's jitter seeds 1-5.  Every realization: no NaN, bonds never heal, an avalanche (one
    increment drops more than half the peak and breaks at least 2 bonds) reported as not converged,
    72 bonds (a 6 x 4 periodic triangular lattice: 24 discs x 6 / 2).  On the mean over the seeds,
    against the band reference mean - K std / sqrt(5), K = 4: the drop is at least 0.63 of the peak
    (the old check, the whole stress lost (> 0.99) for one seed, holds for 2 of 5) and at least 3.8
    bonds break (old: >= 4 for one seed; seed 5 breaks 4).  The case's 'before_avalanche_converged'
    holds for 4 of the 5 seeds (seed 5: an earlier increment needs more than 800 steps): reported, not
    asserted."""
    drops, broken = [], []
    for seed in LATTICE_SEEDS:
        _with_lattice_seed(seed, monkeypatch)
        res = case_avalanche_rve(quick=True)
        monkeypatch.undo()
        _without(res, ("before_avalanche_converged",))
        m = res["margins"]
        assert m["n_bonds"] == 72 and np.all(np.isfinite(m["sxx_Pa"]))
        drops.append(m["drop_Pa"] / m["peak_sxx_Pa"])
        broken.append(m["bonds_broken_in_avalanche"])
    n = len(LATTICE_SEEDS)
    assert np.mean(drops) >= REF_DROP[0] - K * REF_DROP[1] / np.sqrt(n) > 0.5, drops
    assert np.mean(broken) >= REF_BROKEN[0] - K * REF_BROKEN[1] / np.sqrt(n), broken


def _avalanche_macro(res):
    """Every realization: the case's checks but 'ample_runs_through_snap_back', which also asks the
    ample run to complete (a realization's luck: lattice seeds 2 and 6 stop at t = 0.92 and 0.91 with
    the step below dt_min, after the snap-back); instead the ample run passes its peak and falls below
    half of it (to 0.045-0.17 of the peak over seeds 1-7) and ends completed or stopped with a reason;
    the tight run stops at the peak (1 % strain at t = 0.5) after at least 4 converged steps."""
    _without(res, ("ample_runs_through_snap_back",))
    tight, ample = res["margins"]["tight"], res["margins"]["ample"]
    assert tight["converged_steps"] >= 4 and tight["t_stop"] <= 0.6
    sxx = ample["sxx_Pa"]
    i = int(np.argmax(sxx))
    assert max(sxx) > 1e5 and i < len(sxx) - 1 and min(sxx[i:]) < 0.5 * max(sxx)
    assert ample["completed"] or ample["stop_reason"]


def test_bond_avalanche_cuts_the_macro_step_and_the_run_continues():
    _avalanche_macro(case_avalanche_macro(quick=True))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 6])
def test_bond_avalanche_macro_other_lattice_seeds(seed, monkeypatch):
    """The same checks on lattices whose ample run stops after the snap-back (seeds 2 and 6)."""
    _with_lattice_seed(seed, monkeypatch)
    _avalanche_macro(case_avalanche_macro(quick=True))
