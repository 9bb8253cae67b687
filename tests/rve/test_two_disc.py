"""Two-disc closed forms: restitution, energy, Coulomb slip, bond breaking, rolling limit."""
import math

import numpy as np
import pytest

from femdem_rve.contact_law import contact_forces
from femdem_rve.engine import run_steps
from femdem_rve.kernel_bundles import CellLaw, CellState, Contacts
from femdem_rve.params import DemParams

from conftest import two_disc_state


def _kinetic(st):
    return 0.5 * float(np.sum(st.mass * np.sum(st.u ** 2, axis=1)) + np.sum(st.inertia * st.omega ** 2))


@pytest.mark.parametrize("zeta", [0.1, 0.3, 0.6])
def test_restitution_matches_damping_ratio(zeta):
    # linear spring-dashpot, m_eff = m1 m2/(m1+m2), c_n = 2 zeta sqrt(m_eff kn):
    # e = exp(-zeta pi / sqrt(1 - zeta^2)) exactly for the continuous problem.
    p = DemParams(kn=1e5, ks_kn=0.0, friction_deg=0.0, viscous=True, viscous_zeta=zeta,
                  dt_safety=0.002)
    st = two_disc_state(p)
    v = 0.1
    st.u[0, 0], st.u[1, 0] = v, -v
    run_steps(st, p, n_total=10_000)
    e = (st.u[1, 0] - st.u[0, 0]) / (2 * v)
    # the dashpot uses the half-step (leapfrog) velocity: an O(omega dt) error, ~1e-3 here
    assert e == pytest.approx(math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2)), rel=5e-3)


def test_energy_conserved_without_damping():
    # frictionless (a frictional contact dissipates by sliding as F_n -> 0 at separation)
    p = DemParams(kn=1e5, ks_kn=0.5, friction_deg=0.0, viscous=False, dt_safety=0.002)
    st = two_disc_state(p)
    st.u[0] = [0.1, 0.02]
    st.u[1] = [-0.1, -0.01]
    e0 = _kinetic(st)
    out = run_steps(st, p, n_total=10_000)
    assert out["n_active"] == 0 and st.u[0, 0] < 0.0          # collided and separated
    assert abs(_kinetic(st) / e0 - 1.0) < 1e-6


def _single_contact(overlap, ri=1e-3, rj=1e-3, side=0.1):
    d = ri + rj - overlap
    s = np.array([[0.5, 0.5], [0.5 + d / side, 0.5]])
    h = np.eye(2) * side
    return s, h, np.array([ri, rj])


def _call(s, h, radius, u, omega, fs, fn, kn, ks_kn, mu_deg, dt, bonded=None, coh=0.0, ten=0.0,
          mr=None, kr=0.0, eta=0.0):
    f = np.zeros((2, 2)); tq = np.zeros(2); out = np.zeros(8)
    pi = np.array([0], np.int32); pj = np.array([1], np.int32); img = np.zeros((1, 2), np.int32)
    n = len(radius)
    cell = CellState(s, u, np.zeros(n), omega, radius, np.ones(n), np.ones(n), f, tq, s.copy(), h, h.copy())
    law = CellLaw(kn, 1.0, ks_kn, math.tan(math.radians(mu_deg)), coh, ten, 0.0, kr, eta, None, None)
    contact_forces(cell, Contacts(pi, pj, img, fs, fn, bonded, mr), 1, law, np.zeros((2, 2)), dt, out, True)
    return f, tq, out


def test_tangential_slip_starts_exactly_at_coulomb_limit():
    kn, ks_kn, mu = 1e6, 0.5, 25.0
    s, h, r = _single_contact(1e-5)
    fs = np.zeros(1); fn = np.zeros(1)
    u = np.array([[0.0, 0.0], [0.0, 1e-1]])     # j slides along +t = +y
    dt = 1e-6
    limit = kn * 1e-5 * math.tan(math.radians(mu))
    ks = ks_kn * kn
    hist = []
    for k in range(1, 200):
        _call(s, h, r, u, np.zeros(2), fs, fn, kn, ks_kn, mu, dt)
        hist.append(fs[0])
        expected = -min(ks * 1e-1 * dt * k, limit)
        # 1e-9: the overlap is rebuilt from positions (rounding of 0.5 + d/side)
        assert fs[0] == pytest.approx(expected, rel=1e-9, abs=0.0)
    assert hist[-1] == pytest.approx(-limit, rel=1e-9)
    first_slip = int(np.argmax(np.isclose(hist, -limit, rtol=1e-9, atol=0.0))) + 1
    assert first_slip == math.ceil(limit / (ks * 1e-1 * dt))   # slip starts exactly there
    assert hist[0] > -limit


def test_cohesion_adds_to_slip_limit_and_breaks_bond():
    kn, ks_kn, mu, coh = 1e6, 0.5, 25.0, 2e3
    s, h, r = _single_contact(1e-5)
    fcoh = coh * 2 * 1e-3                           # THE convention: c 2 min(R) 1 m
    limit_b = fcoh + kn * 1e-5 * math.tan(math.radians(mu))
    ks = ks_kn * kn
    step = 0.999 * limit_b / ks                     # tangential displacement just below
    fs = np.array([0.0]); fn = np.zeros(1); bo = np.array([1], np.uint8)
    u = np.array([[0.0, 0.0], [0.0, step]])
    _call(s, h, r, u, np.zeros(2), fs, fn, kn, ks_kn, mu, 1.0, bonded=bo, coh=coh, ten=0.0)
    assert bo[0] == 1 and fs[0] == pytest.approx(-0.999 * limit_b, rel=1e-12)
    u[1, 1] = 0.002 * limit_b / ks
    f, tq, out = _call(s, h, r, u, np.zeros(2), fs, fn, kn, ks_kn, mu, 1.0, bonded=bo, coh=coh)
    assert bo[0] == 0 and out[6] == 1
    assert fs[0] == pytest.approx(-kn * 1e-5 * math.tan(math.radians(mu)), rel=1e-12)


@pytest.mark.parametrize("factor,survives", [(0.999999, True), (1.000001, False)])
def test_bond_breaks_exactly_at_tensile_resistance(factor, survives):
    kn, ten = 1e6, 5e3
    fmin = ten * 2 * 1e-3
    s, h, r = _single_contact(-factor * fmin / kn)   # a gap: tension kn*delta
    fs = np.zeros(1); fn = np.zeros(1); bo = np.array([1], np.uint8)
    f, tq, out = _call(s, h, r, np.zeros((2, 2)), np.zeros(2), fs, fn, kn, 0.5, 20.0, 1e-6,
                       bonded=bo, coh=1e9, ten=ten)
    if survives:
        assert bo[0] == 1 and fn[0] == pytest.approx(-factor * fmin, rel=1e-9)
        assert f[1, 0] == pytest.approx(factor * fmin * -1.0, rel=1e-9)   # pulled back to i
    else:
        assert bo[0] == 0 and fn[0] == 0.0 and np.all(f == 0.0) and out[6] == 1


def test_rolling_moment_limit():
    kn, ks_kn, eta = 1e6, 0.5, 0.3
    s, h, r = _single_contact(1e-5, 1e-3, 2e-3)
    reff = 1e-3 * 2e-3 / 3e-3
    kr = 0.7 * ks_kn * kn * reff ** 2
    mmax = eta * reff * kn * 1e-5
    fs = np.zeros(1); fn = np.zeros(1); mr = np.zeros(1)
    omega = np.array([0.0, 20.0])
    dt = 1e-5
    for k in range(1, 400):
        f, tq, out = _call(s, h, r, np.zeros((2, 2)), omega, fs, fn, kn, 0.0, 30.0, dt,
                           mr=mr, kr=kr, eta=eta)
        assert mr[0] == pytest.approx(-min(kr * 20.0 * dt * k, mmax), rel=1e-9)
        assert tq[1] == pytest.approx(mr[0], rel=1e-12) and tq[0] == pytest.approx(-mr[0], rel=1e-12)
    assert mr[0] == pytest.approx(-mmax, rel=1e-9)
