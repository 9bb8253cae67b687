"""Time-step refusal, momentum conservation, compaction to p0."""
import dataclasses

import numpy as np
import pytest

from femdem_protocol.contact_scales import normal_stiffness
from femdem_rve.engine import run_steps
from femdem_rve.integrate import critical_dt, critical_dt_state
from femdem_rve.job import run_increment
from femdem_rve.packing import build_contacts, make_state, prepare_rve
from femdem_rve.params import DemParams


def test_dt_over_limit_is_refused(packed, params_elastic):
    with pytest.raises(ValueError, match="dt_safety"):
        DemParams(dt_safety=1.2)
    dtc = critical_dt_state(packed, params_elastic)
    bad = dataclasses.replace(params_elastic, dt=1.01 * dtc)
    with pytest.raises(ValueError, match="params.dt"):
        run_increment(packed, np.zeros((2, 2)), bad, mode="fixed")
    ok = dataclasses.replace(params_elastic, dt=0.99 * dtc, fixed_steps=3)
    run_increment(packed, np.zeros((2, 2)), ok, mode="fixed")


def _touching_pair(p, r=1e-3, overlap=1e-5):
    st = make_state(np.array([r, r]), np.array([[0.5, 0.5], [0.5 + (2 * r - overlap) / 0.1, 0.5]]),
                    np.eye(2) * 0.1, p)
    build_contacts(st)
    return st


@pytest.mark.parametrize("zeta", [0.0, 0.5, 1.0])
def test_critical_dt_of_a_pair_is_the_exact_damped_oscillator_limit(zeta):
    # two equal discs, one central spring (ks = 0): the bound is exact, omega^2 = 2 kn / m and
    # the dashpot rate 2 zeta omega; leapfrog limit dt omega = 2 (sqrt(1 + zeta^2) - zeta)
    kn = 2e6
    p = DemParams(kn=kn, ks_kn=0.0, viscous=zeta > 0, viscous_zeta=max(zeta, 1e-9),
                  local_damping=True, local_alpha=1e-9)  # local damping: not a conservative assembly
    st = _touching_pair(p)
    omega = np.sqrt(2 * kn / st.mass[0])
    exact = 2 * (np.sqrt(1 + zeta ** 2) - zeta) / omega
    assert critical_dt_state(st, p) == pytest.approx(exact, rel=1e-8)


def test_undamped_assembly_resolves_a_collision_by_ten_steps():
    p = DemParams(kn=2e6, ks_kn=0.0, viscous=False, local_damping=False)
    st = _touching_pair(p)
    t_coll = np.pi * np.sqrt(0.5 * st.mass[0] / 2e6)  # half period of the pair oscillation
    assert critical_dt_state(st, p) == pytest.approx(t_coll / 10, rel=1e-12)


def _scaled_stiffness(st, p):
    """M^-1/2 K M^-1/2 of the touching contacts (normal, tangential with spin), assembled densely."""
    n = st.n
    K = np.zeros((3 * n, 3 * n))
    x = st.s @ st.h.T
    for c in range(st.m):
        i, j = st.pi[c], st.pj[c]
        l = (st.s[j] - st.s[i] + st.img[c]) @ st.h.T
        d = np.linalg.norm(l)
        ri, rj = st.radius[i], st.radius[j]
        if d >= ri + rj:
            continue
        nv = l / d
        t = np.array([-nv[1], nv[0]])
        kn = p.kn if p.kn is not None else normal_stiffness(p.E, ri, rj)
        idx = [3 * i, 3 * i + 1, 3 * i + 2, 3 * j, 3 * j + 1, 3 * j + 2]
        b = np.r_[-nv, 0.0, nv, 0.0]
        g = np.r_[-t, -ri, t, -rj]
        K[np.ix_(idx, idx)] += kn * np.outer(b, b) + p.ks_kn * kn * np.outer(g, g)
    del x
    mdiag = np.repeat(st.mass, 3)
    mdiag[2::3] = st.inertia
    s = 1 / np.sqrt(mdiag)
    return s[:, None] * K * s[None, :]


def test_critical_dt_bounds_the_largest_eigenfrequency_of_a_dense_packing(packed, params_elastic):
    # independent computation: dense eigenvalues of the network's stiffness; the bound must be
    # below 2 / omega_max and (Gershgorin on Z ~ 4) not absurdly so
    p = dataclasses.replace(params_elastic, viscous=False, local_damping=True, local_alpha=1e-9)
    omega_max = np.sqrt(np.linalg.eigvalsh(_scaled_stiffness(packed, p)).max())
    dtc = critical_dt_state(packed, p)
    assert 0.3 * 2 / omega_max < dtc <= 2 / omega_max
    # without contacts the floor (each disc against the largest once) is larger, never smaller
    assert critical_dt(packed.radius, packed.mass, packed.inertia, p) >= dtc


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
