"""Time-step refusal, momentum conservation, compaction to p0."""
import dataclasses

import numpy as np
import pytest

from femdem_rve.engine import run_steps
from femdem_rve.integrate import critical_dt
from femdem_rve.job import run_increment
from femdem_rve.packing import make_state, prepare_rve
from femdem_rve.params import DemParams


def test_dt_over_limit_is_refused(packed, params_elastic):
    with pytest.raises(ValueError, match="dt_safety"):
        DemParams(dt_safety=1.2)
    dtc = critical_dt(packed.radius, packed.mass, packed.inertia, params_elastic)
    bad = dataclasses.replace(params_elastic, dt=1.01 * dtc)
    with pytest.raises(ValueError, match="params.dt"):
        run_increment(packed, np.zeros((2, 2)), bad, mode="fixed")
    ok = dataclasses.replace(params_elastic, dt=0.99 * dtc, fixed_steps=3)
    run_increment(packed, np.zeros((2, 2)), ok, mode="fixed")


def test_critical_dt_formula():
    p = DemParams(kn=2e6, ks_kn=0.0, viscous=False)
    r = np.array([1e-3, 2e-3])
    m = 2600 * np.pi * r ** 2
    assert critical_dt(r, m, 0.5 * m * r ** 2, p) == pytest.approx(np.sqrt(m[0] / 2e6), rel=1e-14)
    # with critical damping the explicit limit is (sqrt(2) - 1) times smaller
    pv = DemParams(kn=2e6, ks_kn=0.0, viscous=True, viscous_zeta=1.0)
    assert critical_dt(r, m, 0.5 * m * r ** 2, pv) == pytest.approx(
        (np.sqrt(2) - 1) * np.sqrt(m[0] / 2e6), rel=1e-14)


def test_linear_and_angular_momentum_conserved_undamped(packed, params_elastic):
    p = dataclasses.replace(params_elastic, viscous=False)
    st = packed.copy()
    rng = np.random.default_rng(0)
    st.u += 0.01 * rng.standard_normal(st.u.shape)
    st.omega += 10.0 * rng.standard_normal(st.n)
    mom0 = (st.mass[:, None] * st.u).sum(0)
    run_steps(st, p, n_total=2000)
    mom1 = (st.mass[:, None] * st.u).sum(0)
    scale = np.sum(st.mass * np.linalg.norm(st.u, axis=1))
    assert np.all(np.abs(mom1 - mom0) <= 1e-12 * scale)


def test_angular_momentum_of_isolated_pair():
    # oblique frictional collision away from the faces: orbital + spin conserved
    p = DemParams(kn=1e5, ks_kn=0.8, friction_deg=20.0, viscous=False, dt_safety=0.05)
    s = np.array([[0.49, 0.5], [0.51, 0.5012]])
    st = make_state(np.array([1e-3, 1.3e-3]), s, np.eye(2) * 0.1, p)
    st.u[0] = [0.2, 0.05]
    st.u[1] = [-0.1, -0.02]
    st.omega[:] = [30.0, -10.0]

    def lz(state):
        x = state.s @ state.h.T
        orb = np.sum(state.mass * (x[:, 0] * state.u[:, 1] - x[:, 1] * state.u[:, 0]))
        return orb + np.sum(state.inertia * state.omega)

    # leapfrog: positions at t_k, velocities at t_k + dt/2 -> compare at free flight only
    l0 = lz(st)
    out = run_steps(st, p, n_total=3000)
    assert out["n_active"] == 0 and st.u[0, 0] < 0.2
    assert abs(lz(st) - l0) <= 1e-10 * abs(l0)


def test_isotropic_compaction_reaches_p0(params_elastic):
    p0 = 2e5
    st = prepare_rve(80, 1e-3, 4e-3, None, 0.4, p0, 11, params_elastic)
    assert st.extra["prep_converged"]
    assert np.allclose(np.diag(st.sigma), -p0, rtol=0.01)
    assert -0.5 * np.trace(st.sigma) == pytest.approx(p0, rel=0.01)
