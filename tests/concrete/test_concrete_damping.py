"""The post-peak measures of femdem_studies.concrete.damping on piecewise-linear curves with closed-form
answers (no DEM run)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest
from femdem_studies.concrete.damping import failure_energetics, first_drop, first_peak, stress_at_strain_multiples

EP, SP = 1.5e-3, 14e6   # peak strain [-], peak stress [Pa]


def _triangle(n=3001):
    """Linear rise to (EP, SP), linear fall to zero at 3 EP (records every 3 EP / (n - 1))."""
    e = np.linspace(0.0, 3 * EP, n)
    s = np.where(e <= EP, SP * e / EP, SP * (3 * EP - e) / (2 * EP))
    return e, s


def test_stress_at_multiples_of_the_peak_strain():
    """Falling linearly from the peak to zero at 3 ε_p: σ/peak = 1 - (m - 1)/2, i.e. 0.75 at 1.5 ε_p and
    0.5 at 2 ε_p (exact up to rounding); NaN past the end of the curve; sign-blind (tension)."""
    e, s = _triangle()
    got = stress_at_strain_multiples(e, s, (1.5, 2.0, 4.0))
    assert got["1.5"] == pytest.approx(0.75, abs=1e-9)
    assert got["2"] == pytest.approx(0.5, abs=1e-9)
    assert math.isnan(got["4"])
    assert stress_at_strain_multiples(-e, -s)["2"] == pytest.approx(0.5, abs=1e-9)


def test_first_peak_ignores_a_later_higher_reloading():
    """A collapse to 0.5 of the first peak followed by re-hardening above it: the first peak is kept;
    a start-up dip while the stress is below half the global maximum is not a collapse."""
    s = np.array([0.0, 0.2, 0.05, 1.0, 5.0, 10.0, 5.0, 8.0, 12.0, 1.0])
    assert first_peak(s) == 5
    assert first_peak(-s) == 5
    assert first_peak(np.array([0.0, 1.0, 2.0, 3.0])) == 3


def test_failure_energetics_of_a_triangle():
    """Work to the 0.3-peak point of the triangle (width·height·area): rise 0.5 σ_p ε_p plus the fall from
    σ_p to 0.3 σ_p over 1.4 ε_p, (1 + 0.3)/2·1.4 σ_p ε_p; the kinetic maximum is the largest record up to
    that point (a later spike is ignored)."""
    e, s = _triangle()
    ke = np.zeros_like(e)
    ke[len(e) // 2] = 3.0          # before failure (at 1.5 ε_p)
    ke[-1] = 100.0                 # after failure
    res = SimpleNamespace(strain=e, stress=s, kinetic=ke)
    got = failure_energetics(res, "compression")
    w, h = 0.10, 0.10
    area = 0.5 * SP * EP + 0.65 * 1.4 * SP * EP
    assert got["work_fail"] == pytest.approx(w * h * area, rel=2e-3)   # the record just below 0.3
    assert got["kinetic_fail"] == 3.0
    assert got["strain_fail"] == pytest.approx(EP + 1.4 * EP, rel=2e-3)


def test_first_drop_in_wave_transits():
    """Records every step of dt: the fall from 0.9 to 0.6 of the peak of the triangle spans 0.6 ε_p of
    strain, i.e. 0.6 ε_p / (3 ε_p) · (n - 1) steps; in transits height / sqrt(E_sec / ρ) with E_sec = σ_p / ε_p.
    The first dip of a monotonic fall is its lowest value (0 here)."""
    n = 3001
    e, s = _triangle(n)
    dt, height, rho = 1e-7, 0.1, 18720.0
    res = SimpleNamespace(strain=e, stress=s, step=np.arange(n), dt=dt)
    got = first_drop(res, height, rho)
    steps = 0.6 / 3.0 * (n - 1)
    transit = height / math.sqrt(SP / EP / rho)
    assert got["drop_steps"] == pytest.approx(steps, abs=2)
    assert got["drop_transits"] == pytest.approx(steps * dt / transit, rel=5e-3)
    assert got["dip"] == pytest.approx(0.0, abs=1e-12)
