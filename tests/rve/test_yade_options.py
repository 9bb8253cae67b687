"""YADE-compatible contact options (issue 23 point 5) against hand computations of YADE's formulas.

The formulas, as YADE's documentation states them (https://yade-dem.org/doc/yade.wrapper.html):

* ``Ip2_CohFrictMat_CohFrictMat_CohFrictPhys``: "the adhesion will be a_i = C_i min(R_1, R_2)^2,
  i = n, s" and "the rotational stiffnesses are defined by k_s alpha_i R_1 R_2";
* ``Law2_ScGeom6D_CohFrictPhys_CohesionMoment``: ``F_n = min(k_n u_n, a_n)`` (tension positive; a fragile
  bond breaks past it), ``F_s^max = F_n tan(phi) + a_s``; with ``always_use_moment_law = False``
  "compute moments only for cohesive contacts"; the rolling limit ``|M| <= maxRollPl |F_n|`` with
  ``maxRollPl = etaRoll min(R_1, R_2)`` for one material (``pkg/dem/CohesiveFrictionalContactLaw.cpp``).

femdem's options: ``bond_strength_rule = "yade-CohFrictPhys"``, ``rolling_rule = "yade-CohesionMoment"``,
a fixed ``dt``, the biaxial servo at a zero or tensile lateral stress. Forces are per metre thickness:
YADE's force [N] is femdem's force per metre [N/m] (docs/contact-law.md).
"""
import dataclasses
import math

import numpy as np
import pytest

from femdem_protocol.scene import SceneError, parse_scene
from femdem_rve.contact_law import contact_forces
from femdem_rve.engine import run_steps, time_step
from femdem_rve.from_scene import params_from_scene
from femdem_rve.integrate import critical_dt_state
from femdem_rve.kernel_bundles import CellLaw, CellState, Contacts
from femdem_rve.mixed import run_mixed
from femdem_rve.packing import make_state, prepare_rve
from femdem_rve.params import DemParams

KN = 1e6          # constant normal stiffness [N/m/m]
SIDE = 0.1        # cell side [m]


def _row(radii, overlaps):
    """Discs on the x axis, consecutive pairs with the given overlaps [m] (< 0: a gap)."""
    x = [0.3 * SIDE]
    for k in range(1, len(radii)):
        x.append(x[-1] + radii[k - 1] + radii[k] - overlaps[k - 1])
    s = np.array([[xi / SIDE, 0.5] for xi in x])
    return s, np.eye(2) * SIDE, np.asarray(radii, float)


def _forces(s, h, radius, pairs, *, u=None, omega=None, fs=None, mr=None, bonded=None, ks_kn=0.5,
            mu_deg=30.0, coh=0.0, ten=0.0, beta=0.0, kr=0.0, eta=0.0, dt=1e-5, yade_bond=False, yade_roll=False):
    """One call of the periodic cell's force kernel on the listed contacts (history arrays in place)."""
    n = len(radius)
    m = len(pairs)
    u = np.zeros((n, 2)) if u is None else u
    omega = np.zeros(n) if omega is None else omega
    fs = np.zeros(m) if fs is None else fs
    f = np.zeros((n, 2))
    tq = np.zeros(n)
    out = np.zeros(8)
    pi = np.array([p[0] for p in pairs], np.int32)
    pj = np.array([p[1] for p in pairs], np.int32)
    cell = CellState(s, u, np.zeros(n), omega, radius, np.ones(n), np.ones(n), f, tq, s.copy(), h, h.copy())
    law = CellLaw(KN, 1.0, ks_kn, math.tan(math.radians(mu_deg)), coh, ten, beta, kr, eta, None, None,
                  yade_bond, yade_roll)
    contacts = Contacts(pi, pj, np.zeros((m, 2), np.int32), fs, np.zeros(m), bonded, mr)
    contact_forces(cell, contacts, m, law, np.zeros((2, 2)), dt, out, True)
    return f, tq, out


# ---- bond strength: a = C min(R1, R2)^2 ------------------------------------------------------------

@pytest.mark.parametrize("factor,survives", [(0.999999, True), (1.000001, False)])
def test_two_discs_bond_breaks_in_tension_exactly_at_yade_strength(factor, survives):
    # unequal discs: min(R)^2 = (0.8 mm)^2; the femdem rule would give 2 min(R) = 1.6 mm (2000x more)
    ten = 5e6
    a_n = ten * 0.8e-3 ** 2                         # YADE: normalCohesion min(R1,R2)^2 = 3.2 N
    s, h, r = _row([0.8e-3, 1.5e-3], [-factor * a_n / KN])
    bo = np.array([1], np.uint8)
    fs = np.zeros(1)
    f, _, out = _forces(s, h, r, [(0, 1)], bonded=bo, fs=fs, coh=1e12, ten=ten, yade_bond=True)
    if survives:
        assert bo[0] == 1 and f[1, 0] == pytest.approx(-factor * a_n, rel=1e-9)   # j pulled back to i
    else:
        assert bo[0] == 0 and out[6] == 1 and np.all(f == 0.0)
    # the same gap under femdem's rule (strength 2 min(R) 1 m, 2000x larger) keeps the bond
    bo = np.array([1], np.uint8)
    _forces(s, h, r, [(0, 1)], bonded=bo, coh=1e12, ten=ten)
    assert bo[0] == 1


@pytest.mark.parametrize("factor,survives", [(0.999, True), (1.001, False)])
def test_two_discs_bond_breaks_in_shear_exactly_at_yade_strength(factor, survives):
    # F_s^max = a_s + F_n tan(phi), a_s = shearCohesion min(R1,R2)^2
    coh, mu, delta = 2e7, 25.0, 1e-5
    r1, r2 = 1.2e-3, 0.9e-3
    a_s = coh * min(r1, r2) ** 2
    limit = a_s + KN * delta * math.tan(math.radians(mu))
    ks = 0.5 * KN
    s, h, r = _row([r1, r2], [delta])
    bo = np.array([1], np.uint8)
    fs = np.zeros(1)
    u = np.array([[0.0, 0.0], [0.0, factor * limit / ks]])     # j moves along +t by u dt, dt = 1 s
    _forces(s, h, r, [(0, 1)], u=u, fs=fs, bonded=bo, mu_deg=mu, coh=coh, ten=1e12, dt=1.0, yade_bond=True)
    if survives:
        assert bo[0] == 1 and fs[0] == pytest.approx(-factor * limit, rel=1e-6)
    else:   # broken: the pair slides at its friction limit F_n tan(phi)
        assert bo[0] == 0 and fs[0] == pytest.approx(-KN * delta * math.tan(math.radians(mu)), rel=1e-6)


def test_engine_maps_the_bond_rule_onto_the_kernel():
    # through DemParams and run_steps: the pair breaks at ten min(R)^2, not at ten 2 min(R)
    ten = 5e6
    r = [0.8e-3, 1.5e-3]
    a_n = ten * r[0] ** 2
    for factor, survives in ((0.999, True), (1.001, False)):
        p = DemParams(kn=KN, ks_kn=0.5, friction_deg=30.0, bonds=True, tensile_Pa=ten, cohesion_Pa=1e12,
                      bond_strength_rule="yade-CohFrictPhys", viscous=False)
        s, h, radius = _row(r, [-factor * a_n / KN])
        st = make_state(radius, s, h, p)
        st.bonded = np.ones(st.m, np.uint8)
        run_steps(st, p, n_total=1)
        assert (st.broken_bonds == 0) is survives


# ---- rolling resistance on cohesive contacts only ---------------------------------------------------

def test_triplet_rolling_moment_on_the_bond_only_with_yade_stiffness_and_limit():
    # discs 0-1 bonded, 1-2 touching without a bond; spins give both contacts a relative rotation
    r = [1.0e-3, 2.0e-3, 1.5e-3]
    d01, d12 = 1e-5, 2e-5
    s, h, radius = _row(r, [d01, d12])
    alpha, eta, ks_kn, dt = 0.7, 0.4, 0.5, 1e-5
    ks = ks_kn * KN
    kr = alpha * ks * r[0] * r[1]                # YADE: k_r = alpha_r k_s R1 R2
    mmax = eta * min(r[0], r[1]) * KN * d01      # YADE: eta min(R1,R2) |F_n|
    omega = np.array([-5.0, 15.0, -30.0])
    bo = np.array([1, 0], np.uint8)
    fs = np.zeros(2)
    mr = np.zeros(2)
    for k in range(1, 300):
        _, tq, _ = _forces(s, h, radius, [(0, 1), (1, 2)], omega=omega, fs=fs, mr=mr, bonded=bo, ks_kn=ks_kn,
                           coh=1e12, ten=1e12, beta=alpha, eta=eta, dt=dt, yade_bond=True, yade_roll=True)
        expected = -min(kr * (omega[1] - omega[0]) * dt * k, mmax)
        assert mr[0] == pytest.approx(expected, rel=1e-9)
        assert mr[1] == 0.0                                  # no bond: no moment (YADE's default)
        # torques: -a_i F_s - M on i, -a_j F_s + M on j (lever arms a = d R / (R_i + R_j))
        dist = np.array([r[0] + r[1] - d01, r[1] + r[2] - d12])
        a0 = dist[0] * r[0] / (r[0] + r[1])
        a1 = dist[0] * r[1] / (r[0] + r[1])
        a1b = dist[1] * r[1] / (r[1] + r[2])
        a2 = dist[1] * r[2] / (r[1] + r[2])
        assert tq[0] == pytest.approx(-a0 * fs[0] - mr[0], rel=1e-9)
        assert tq[1] == pytest.approx(-a1 * fs[0] + mr[0] - a1b * fs[1], rel=1e-9)
        assert tq[2] == pytest.approx(-a2 * fs[1], rel=1e-9)
    assert mr[0] == pytest.approx(-mmax, rel=1e-9)           # the limit is reached and held
    # femdem's rule on the same triplet: both contacts roll, with k_r = beta k_s R_eff^2
    mr2 = np.zeros(2)
    _forces(s, h, radius, [(0, 1), (1, 2)], omega=omega, fs=np.zeros(2), mr=mr2, bonded=np.array([1, 0], np.uint8),
            ks_kn=ks_kn, coh=1e12, ten=1e12, beta=alpha, eta=eta, dt=dt)
    reff = r[0] * r[1] / (r[0] + r[1])
    assert mr2[0] == pytest.approx(-alpha * ks * reff ** 2 * 20.0 * dt, rel=1e-9) and mr2[1] != 0.0


def test_bond_in_tension_keeps_a_moment_limited_by_abs_normal_force():
    # YADE's limit uses |F_n| (normalForce.norm()): a bond in tension carries a moment; femdem's rule none
    r = [1.0e-3, 1.0e-3]
    gap = 2e-6
    s, h, radius = _row(r, [-gap])
    alpha, eta = 1.0, 0.5
    mmax = eta * 1.0e-3 * KN * gap
    mr = np.zeros(1)
    omega = np.array([0.0, 50.0])
    for _ in range(200):
        _forces(s, h, radius, [(0, 1)], omega=omega, mr=mr, bonded=np.array([1], np.uint8), coh=1e12, ten=1e12,
                beta=alpha, eta=eta, dt=1e-5, yade_bond=True, yade_roll=True)
    assert mr[0] == pytest.approx(-mmax, rel=1e-9)
    mr[0] = 0.0
    _forces(s, h, radius, [(0, 1)], omega=omega, mr=mr, bonded=np.array([1], np.uint8), coh=1e12, ten=1e12,
            beta=alpha, eta=eta, dt=1e-5)
    assert mr[0] == 0.0


def test_moment_vanishes_when_the_bond_breaks_in_shear():
    # the step the bond fails (YADE: cohesionBroken set before the moment law) the moment is gone, history reset
    r = [1.0e-3, 1.0e-3]
    s, h, radius = _row(r, [1e-5])
    coh = 1e6
    mr = np.array([-1e-6])
    bo = np.array([1], np.uint8)
    u = np.array([[0.0, 0.0], [0.0, 10.0 * coh * 1e-6 / (0.5 * KN)]])   # 10x the shear strength
    _, tq, out = _forces(s, h, radius, [(0, 1)], u=u, omega=np.array([0.0, 1.0]), mr=mr, bonded=bo, coh=coh,
                         ten=1e12, beta=1.0, eta=1.0, dt=1.0, yade_bond=True, yade_roll=True)
    assert bo[0] == 0 and out[6] == 1 and mr[0] == 0.0


def test_critical_step_counts_yade_rolling_stiffness():
    # Gershgorin row of two equal discs with moments: the kr term uses alpha ks R1 R2 under the YADE rule
    base = DemParams(kn=KN, ks_kn=0.5, friction_deg=30.0, bonds=True, moments=True, rolling_beta=3.0,
                     tensile_Pa=1.0, cohesion_Pa=1.0, viscous=False, local_damping=True, local_alpha=0.1)
    s, h, radius = _row([1e-3, 1e-3], [1e-6])
    st = make_state(radius, s, h, base)
    st.bonded = np.ones(st.m, np.uint8)
    m, inertia = st.mass[0], st.inertia[0]
    ks = 0.5 * KN
    b = 1.0 / m + 1e-6 / inertia
    for rule, kr in (("all-contacts", 3.0 * ks * 0.5e-3 ** 2), ("yade-CohesionMoment", 3.0 * ks * 1e-6)):
        p = dataclasses.replace(base, rolling_rule=rule)
        w2 = KN * 2.0 / m + ks * 2.0 * b + kr * 2.0 / inertia     # a_i + sqrt(a_i a_j) = 2/m for equal discs
        assert critical_dt_state(st, p) == pytest.approx(2.0 / math.sqrt(w2), rel=1e-10)


# ---- a fixed time step ------------------------------------------------------------------------------

def test_fixed_dt_is_used_exactly():
    p = DemParams(kn=KN, ks_kn=0.5, friction_deg=20.0)
    s, h, radius = _row([1e-3, 1.2e-3], [1e-6])
    st = make_state(radius, s, h, p)
    dtc = critical_dt_state(st, p)
    dt = 0.3712345 * dtc
    pf = dataclasses.replace(p, dt=dt)
    assert time_step(st, pf) == dt
    run_steps(st, pf, n_total=137)
    assert st.dt == dt and st.time == 137 * dt and st.step == 137
    # the same step through the rule gives the same bits as the fixed step set to its value
    a = make_state(radius, s, h, p)
    b = make_state(radius, s, h, dataclasses.replace(p, dt=p.dt_safety * dtc))
    run_steps(a, p, n_total=50)
    run_steps(b, dataclasses.replace(p, dt=p.dt_safety * dtc), n_total=50)
    assert np.array_equal(a.s, b.s) and np.array_equal(a.u, b.u)
    with pytest.raises(ValueError, match="solver.dem.dt"):
        time_step(st, dataclasses.replace(p, dt=1.01 * critical_dt_state(st, p)))


def _scene(**contact):
    return {
        "kind": "dem",
        "material": {"n_grains": 40, "d_min": 1e-3, "d_max": 2e-3, "contact": {"E": 1e9, **contact}},
        "physics": {"bonds": True, "contact_moments": True},
        "solver": {"dem": {"dt": 2.5e-7}},
        "loading": {"type": "biaxial", "lateral_stress": 0.0},
    }


def test_scene_keys_reach_the_parameters():
    sc = parse_scene(_scene(tensile_strength=1e6, cohesion=1e6, rolling_stiffness=0.5, rolling_limit=0.2, kr=3e-3,
                            bond_strength_rule="yade-CohFrictPhys", rolling_rule="yade-CohesionMoment"), "t")
    p = params_from_scene(sc)
    assert (p.bond_strength_rule, p.rolling_rule, p.kr, p.dt) == ("yade-CohFrictPhys", "yade-CohesionMoment",
                                                                  3e-3, 2.5e-7)
    assert sc.loading.lateral_stress == 0.0
    tensile = {**_scene(tensile_strength=1e6, rolling_stiffness=0.5),
               "loading": {"type": "biaxial", "lateral_stress": -2e4}}
    assert parse_scene(tensile, "t").loading.lateral_stress == -2e4
    # defaults: the options are off and the digest of default parameters is unchanged by them
    d = DemParams()
    assert d.bond_strength_rule == "width" and d.rolling_rule == "all-contacts"
    assert dataclasses.replace(d, rolling_rule="yade-CohesionMoment").digest() != d.digest()


@pytest.mark.parametrize("physics,contact,field", [
    ({"bonds": False, "contact_moments": True}, {"rolling_stiffness": 0.5, "rolling_rule": "yade-CohesionMoment"},
     "material.contact.rolling_rule"),
    ({"bonds": False, "contact_moments": False}, {"bond_strength_rule": "yade-CohFrictPhys"},
     "material.contact.bond_strength_rule"),
    ({"bonds": True, "contact_moments": False}, {"tensile_strength": 1e6, "kr": 1e-3}, "material.contact.kr"),
])
def test_scene_refuses_an_option_without_its_effect(physics, contact, field):
    d = _scene(**contact)
    d["physics"] = physics
    with pytest.raises(SceneError, match=field):
        parse_scene(d, "t")


# ---- the biaxial servo at zero and tensile lateral stress ---------------------------------------------

@pytest.fixture(scope="module")
def bonded_rve():
    # E = 1e12 Pa: k_n = 2 E R1R2/(R1+R2) ~ 1e9 N/m/m, so the servo unloads p0 within ~1e-3 lateral strain
    p = DemParams(E=1e12, ks_kn=0.3, friction_deg=28.0, cohesion_Pa=5e6, tensile_Pa=5e6, bonds=True,
                  viscous_zeta=0.5, fixed_steps=200)
    return prepare_rve(60, 1e-3, 2e-3, None, 0.5, 1e5, 3, p), p


@pytest.mark.parametrize("sigma_lat", [1e5, 0.0, -3e4])
def test_servo_holds_zero_and_tensile_lateral_stress_on_a_bonded_packing(bonded_rve, sigma_lat):
    # from the prepared state (sigma_xx = -p0) to a free or a tensile lateral face, and the usual
    # confinement p0 for comparison: 2e-3 axial strain in 20 000 steps (measured: |error| ~ 0.01 p0 in all
    # three; 4 000 steps give 0.03 p0 at p0 and 0.18 p0 at 0, a rate effect, not the target's sign)
    st0, p = bonded_rve
    st = st0.copy()
    p0 = 1e5
    rate = -2e-3 / (20_000 * time_step(st, p))
    rec = run_mixed(st, p, rate, sigma_lat, -2e-3, record_every=100, stress_scale=p0)
    sxx = rec["sigma_lateral"]
    k0 = len(sxx) // 5                                    # after the servo has taken hold
    err = np.abs(sxx[k0:] + sigma_lat) / p0               # target sigma_xx = -sigma_lat (tension positive)
    assert np.percentile(err, 95) < 0.02 and err.max() < 0.05, (err.max(), np.percentile(err, 95))
    assert st.broken_bonds < 0.05 * len(st.bonded)         # the packing held together
    if sigma_lat <= 0.0:
        with pytest.raises(ValueError, match="stress_scale"):
            run_mixed(st0.copy(), p, rate, sigma_lat, -2e-3)
