"""Micro descriptors on hand-built packings with known answers (femdem_rve.micro, femdem_protocol.micro)."""
import dataclasses
import math

import numpy as np
import pytest

from femdem_protocol.micro import MICRO_FIELDS, fabric_anisotropy, gauss_micro_fields, micro_from_info
from femdem_rve.engine import run_steps
from femdem_rve.packing import make_state
from femdem_rve.params import DemParams


R = 1e-3
P0 = DemParams(kn=1e6, ks_kn=0.5, friction_deg=30.0, dt_safety=0.05)


def two_disc_state(params, r=(1e-3, 1e-3), gap=1e-4, side=0.1):
    """Two discs on the x axis in a square periodic cell with a given gap [m] (as tests/rve/conftest.py)."""
    r = np.asarray(r, float)
    d = r.sum() + gap
    s = np.array([[0.5 - 0.5 * d / side, 0.5], [0.5 + 0.5 * d / side, 0.5]])
    return make_state(r, s, np.eye(2) * side, params)


def _micro(state, params=P0):
    from femdem_rve.micro import micro_descriptors

    return micro_descriptors(state, params)


def _square(n=4, overlap=1e-6):
    """n x n discs of radius R on a square lattice of spacing a = 2R - overlap, periodic."""
    a = 2 * R - overlap
    ij = np.array([(i, j) for i in range(n) for j in range(n)], float)
    s = (ij + 0.5) / n
    return make_state(np.full(n * n, R), s, np.eye(2) * n * a, P0), a


def _hexagonal(n=4, rows=4, overlap=1e-6):
    """rows (even) x n discs on a triangular lattice of spacing a, periodic: six neighbours each."""
    a = 2 * R - overlap
    w, hgt = n * a, rows * a * math.sqrt(3) / 2
    x = np.array([((i + 0.5 * (j % 2)) * a, j * a * math.sqrt(3) / 2) for j in range(rows) for i in range(n)])
    s = (x + 0.25 * a) / np.array([w, hgt])
    return make_state(np.full(n * rows, R), s, np.diag([w, hgt]), P0), a


def test_square_lattice():
    st, a = _square()
    m = _micro(st)
    assert m["n_contacts"] == 2 * 16 and m["n_rattlers"] == 0
    assert m["coordination"] == 4.0 and m["coordination_all"] == 4.0
    np.testing.assert_allclose(m["fabric"], 0.5 * np.eye(2), atol=1e-15)
    assert m["fabric_anisotropy"] == pytest.approx(0.0, abs=1e-14)
    assert m["solid_fraction"] == pytest.approx(math.pi * R**2 / a**2, rel=1e-14)
    assert m["sliding_fraction"] == 0.0 and m["broken_bonds"] == 0  # no tangential force, no bonds
    assert set(m) == set(MICRO_FIELDS)


def test_hexagonal_lattice():
    st, a = _hexagonal()
    m = _micro(st)
    assert m["coordination"] == 6.0 and m["coordination_all"] == 6.0 and m["n_contacts"] == 3 * 16
    np.testing.assert_allclose(m["fabric"], 0.5 * np.eye(2), atol=1e-14)
    assert m["fabric_anisotropy"] == pytest.approx(0.0, abs=1e-13)
    assert m["solid_fraction"] == pytest.approx(math.pi / (2 * math.sqrt(3)) * (2 * R / a) ** 2, rel=1e-13)


def test_rattler_is_excluded_from_the_mechanical_coordination():
    st, a = _square(n=4)
    # one small disc in the hole at the centre of four discs, touching none of them
    s = np.vstack([st.s, [[0.5, 0.5]]])
    r = np.append(st.radius, 0.3 * R)
    st2 = make_state(r, s, st.h, P0)
    m = _micro(st2)
    assert m["n_rattlers"] == 1 and m["n_contacts"] == 32
    assert m["coordination"] == 4.0  # (2 N_c - N_1) / (N_p - N_0 - N_1) = 64 / 16
    assert m["coordination_all"] == pytest.approx(64 / 17, rel=1e-15)
    assert m["solid_fraction"] == pytest.approx(math.pi * np.sum(r**2) / (16 * a**2), rel=1e-14)


def test_chain_is_fully_anisotropic():
    # one row of discs touching along x in a tall cell: every normal is e_x
    n, a = 6, 2 * R - 1e-6
    s = np.column_stack([(np.arange(n) + 0.5) / n, np.full(n, 0.5)])
    st = make_state(np.full(n, R), s, np.diag([n * a, 0.1]), P0)
    m = _micro(st)
    np.testing.assert_allclose(m["fabric"], [[1.0, 0.0], [0.0, 0.0]], atol=1e-15)
    assert m["fabric_anisotropy"] == pytest.approx(2.0, rel=1e-15) and m["coordination"] == 2.0


def test_fabric_anisotropy_is_rothenburg_bathurst_a():
    # E(theta) = (1 + a cos 2(theta - theta_a)) / 2pi gives Phi = I/2 + a/4 [[c, s], [s, -c]]
    a, th = 0.3, 0.4
    c, s = math.cos(2 * th), math.sin(2 * th)
    phi = 0.5 * np.eye(2) + 0.25 * a * np.array([[c, s], [s, -c]])
    assert fabric_anisotropy(phi) == pytest.approx(a, rel=1e-14)


def _sheared_pair(du):
    """Two overlapping discs on the x axis, j moved by du along y in one step of the real kernel."""
    p = dataclasses.replace(P0, viscous=False)
    st = two_disc_state(p, gap=-1e-5)
    st.u[1, 1] = du / 1e-7
    run_steps(st, p, n_total=1, dt=1e-7)
    return st, p


def _limit(st):
    """F_n tan mu of the pair at its final geometry [N/m]."""
    d = np.linalg.norm(st.h @ (st.s[1] - st.s[0]))
    return P0.kn * (2 * R - d) * math.tan(math.radians(P0.friction_deg))


def test_sliding_fraction_of_a_pair_pushed_past_coulomb():
    ks = P0.ks_kn * P0.kn
    limit0 = P0.kn * 1e-5 * math.tan(math.radians(P0.friction_deg))  # at the initial overlap 1e-5 m
    st, p = _sheared_pair(2.0 * limit0 / ks)  # twice the elastic slip: the slider clips
    assert abs(st.fs[0]) == pytest.approx(_limit(st), rel=1e-12)
    assert _micro(st, p)["sliding_fraction"] == 1.0
    st, p = _sheared_pair(0.5 * limit0 / ks)  # half of it: elastic
    assert abs(st.fs[0]) < 0.6 * _limit(st)
    assert _micro(st, p)["sliding_fraction"] == 0.0


def test_broken_bonds_of_a_pulled_bonded_pair():
    p = DemParams(kn=1e6, ks_kn=0.5, friction_deg=30.0, bonds=True, tensile_Pa=1e3, cohesion_Pa=1e3, dt_safety=0.05)
    st = two_disc_state(p, gap=0.0)
    st.bonded[:] = 1
    st.u[0, 0], st.u[1, 0] = -1e-3, 1e-3
    run_steps(st, p, n_total=1, dt=1e-4)  # opened by 2e-7 m: tension 0.2 N/m < 2 N/m, the bond holds
    m = _micro(st, p)
    assert m["broken_bonds"] == 0 and m["n_contacts"] == 1  # a bond across a gap is a contact
    run_steps(st, p, n_total=20, dt=1e-4)  # opened past 2e-6 m (F_n,min / k_n): it breaks
    m = _micro(st, p)
    assert m["broken_bonds"] == 1 and m["n_contacts"] == 0 and m["coordination"] == 0.0
    assert m["fabric"] == [[0.0, 0.0], [0.0, 0.0]] and m["sliding_fraction"] == 0.0


def test_micro_from_info_checks_at_the_edge():
    st, _ = _square()
    good = _micro(st)
    assert micro_from_info({}) is None
    out = micro_from_info({"micro": good})
    assert out["fabric"].shape == (2, 2) and out["coordination"] == 4.0
    for key, bad, words in [
        ("fabric", [1.0, 2.0], "shape"),
        ("coordination", float("nan"), "not finite"),
        ("solid_fraction", "x", "not a number"),
    ]:
        with pytest.raises(ValueError, match=rf"\['{key}'\].*{words}"):
            micro_from_info({"micro": {**good, key: bad}})
    with pytest.raises(ValueError, match=r"\['sliding_fraction'\]: missing"):
        micro_from_info({"micro": {k: v for k, v in good.items() if k != "sliding_fraction"}})
    g = gauss_micro_fields([{"micro": good}, {"micro": good}])
    assert g["micro_fabric"].shape == (2, 2, 2) and g["micro_coordination"].shape == (2,)
    assert g["micro_broken_bonds"].dtype == np.int64
    assert gauss_micro_fields([{"micro": good}, {}]) == {}
