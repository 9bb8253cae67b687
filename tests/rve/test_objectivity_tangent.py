"""Objectivity under superposed rigid rotation; contact-network tangent checks."""
import dataclasses

import numpy as np
import pytest

from femdem_rve.job import run_increment
from femdem_rve.packing import prepare_rve
from femdem_rve.tangent import contact_network_tangent


def _rot(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("angle", [0.3, -1.1])
def test_rigid_rotation_rotates_sigma(packed, params_elastic, angle):
    # same number of DEM steps with and without the superposed rotation
    p = dataclasses.replace(params_elastic, substeps=50, fixed_steps=400)
    R = _rot(angle)
    dF = (R - np.eye(2)) @ packed.F
    rot, rr = run_increment(packed, dF, p)
    ref, r0 = run_increment(packed, np.zeros((2, 2)), dataclasses.replace(p, fixed_steps=450))
    assert rr.steps == r0.steps
    expect = R @ r0.sigma @ R.T
    scale = np.max(np.abs(r0.sigma))
    assert np.max(np.abs(rr.sigma - expect)) <= 1e-6 * scale
    # no spurious stress: rotating back gives the unrotated response
    assert np.max(np.abs(R.T @ rr.sigma @ R - r0.sigma)) <= 1e-6 * scale
    np.testing.assert_allclose(rot.F, R, atol=1e-14)


def _fd_tangent(state, params, eps):
    """Central differences of P over one loading step with no relaxation (the affine
    response, i.e. the definition the contact-network tangent approximates)."""
    p = dataclasses.replace(params, substeps=1, fixed_steps=0)
    a = np.zeros((2, 2, 2, 2))
    for k in range(2):
        for l in range(2):
            d = np.zeros((2, 2)); d[k, l] = eps
            _, rp = run_increment(state, d, p, mode="fixed")
            _, rm = run_increment(state, -d, p, mode="fixed")
            a[:, :, k, l] = (rp.P - rm.P) / (2 * eps)
    return a


def test_tangent_matches_its_definition(packed, params_elastic):
    # dashpot off: the one-step FD would otherwise see the viscous force c_n eps d / dt;
    # a high friction angle keeps every contact sticking (a sliding contact has a
    # direction-dependent response that a central difference averages)
    p = dataclasses.replace(params_elastic, viscous=False, friction_deg=80.0)
    a = contact_network_tangent(packed, p)
    fd = _fd_tangent(packed, p, 1e-7)
    assert np.max(np.abs(a - fd)) <= 1e-5 * np.max(np.abs(a))
    # objectivity of the tangent: a rigid spin W gives dP = W P (F = I here)
    w = np.array([[0.0, -1.0], [1.0, 0.0]])
    P = packed.sigma
    # (sigma holds the dashpot part of the last step; the tangent the elastic forces)
    assert np.allclose(np.einsum("ijkl,kl->ij", a, w), w @ P, rtol=0, atol=1e-3 * np.abs(P).max())


def _iso(a):
    """Bulk and shear modulus of the minor-symmetrised isotropic part of A (2D)."""
    s = 0.25 * (a + a.transpose(1, 0, 2, 3) + a.transpose(0, 1, 3, 2) + a.transpose(1, 0, 3, 2))
    k = np.einsum("iikk", s) / 4.0
    g = (np.einsum("ijij", s) - 2.0 * k) / 4.0
    return k, g


@pytest.fixture(scope="module")
def equal_discs(params_elastic):
    p = dataclasses.replace(params_elastic, friction_deg=5.0)
    return prepare_rve(200, 2e-3, 2e-3, "uniform", 0.5, 2e4, 7, p), p


def test_tangent_close_to_voigt_on_isotropic_packing(equal_discs):
    st, p = equal_discs
    a = contact_network_tangent(st, p, slip=False)
    k, g = _iso(a)
    l = np.einsum("ab,mb->ma", st.h, st.s[st.pj] + st.img - st.s[st.pi])
    active = np.sum(np.linalg.norm(l, axis=1) < st.radius[st.pi] + st.radius[st.pj])
    z = 2.0 * active / st.n
    phi = np.sum(np.pi * st.radius ** 2) / abs(np.linalg.det(st.h))
    kv = z * phi * p.kn / (2 * np.pi)
    gv = z * phi * (p.kn + p.ks_kn * p.kn) / (4 * np.pi)
    assert k == pytest.approx(kv, rel=0.05)
    assert g == pytest.approx(gv, rel=0.15)


def test_relaxed_tangent_below_affine_in_elastic_regime(equal_discs):
    st, p = equal_discs
    a = contact_network_tangent(st, p, slip=False)
    eps = 2e-5
    pr = dataclasses.replace(p, fixed_steps=3000, substeps=20)
    d = np.eye(2) * eps
    _, rp = run_increment(st, d, pr)
    _, rm = run_increment(st, -d, pr)
    k_relaxed = np.trace(rp.P - rm.P) / (2 * eps) / 4.0
    k_aff = _iso(a)[0]
    assert 0.3 * k_aff < k_relaxed <= 1.02 * k_aff
