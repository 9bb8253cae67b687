"""Bond softening on a reduced specimen (d_min = 4 mm, dense packing, stress scale 7.2) at the
quasi-static platen velocity 2.5 mm/s (rate-converged, docs/validation.md), against the brittle
bonds: a post-peak branch in tension instead of a snap-back.  A property of this specimen and seed,
which is not the same on every host: the dense compaction's last bits differ between hosts and the
specimen with them (183 discs where the study was made, 181 on an AMD EPYC znver1 host). There the
tension branch needs r = 5 (r = 3: 4 records, r = 5: 31, peak +3.5 %), and the brittle compression
collapse rebounds (its 0.9-0.3 "branch" counts the rebound), so compression is not tested here;
at d_min = 2 mm compression stays a sudden collapse for r <= 30 (docs/validation.md, "Bond
softening")."""
import numpy as np
import pytest
from femdem_macro.concrete_softening import curve_energetics
from femdem_macro.reproduce_concrete import uniaxial_case

V = 2.5e-3
CASES = {("tension", None), ("tension", 5.0)}


@pytest.fixture(scope="module")
def runs():
    out = {}
    for mode, r in sorted(CASES, key=str):
        c = uniaxial_case(mode, 4e-3, velocity=V, keep=True, softening=r, stop_fraction=0.1)
        c.update(curve_energetics(c["_res"], mode))
        out[mode, r] = c
    return out


@pytest.mark.parametrize("mode,r,peak_tol", [("tension", 5.0, 0.05)])
def test_softening_gives_a_post_peak_branch(runs, mode, r, peak_tol):
    """Softening bonds: at least 15 records between 0.9 and 0.3 of the peak on the descending branch,
    down to 0.3 of the peak, and 3 times as many as the brittle run's (at most 5 records: the stress
    drops within a few); peak within
    ``peak_tol`` of the brittle one; no NaN; the largest kinetic energy below a tenth of the platen work
    and below half the brittle run's share (less stored energy released dynamically); the branch falls
    overall (no rebound above its running minimum by more than 0.25 of the peak)."""
    soft, brit = runs[mode, r], runs[mode, None]
    rs = soft["_res"]
    assert brit["branch"]["records"] <= 5
    assert soft["branch"]["records"] >= max(15, 3 * brit["branch"]["records"]) and soft["branch"]["reached_lo"]
    assert soft["peak_stress"] == pytest.approx(brit["peak_stress"], rel=peak_tol)
    assert soft["finite_all"]
    e_soft = soft["kinetic_max"] / soft["platen_work"]
    assert e_soft < 0.1 and e_soft < 0.5 * brit["kinetic_max"] / brit["platen_work"]
    assert soft["branch"]["rebound"] < 0.25
    assert rs.bond_kappa is not None and np.any((rs.bond_kappa > 1.0) & rs.alive)
