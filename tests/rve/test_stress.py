"""Love-Weber stress: closed form for one contact, and the in-loop sum."""
import numpy as np

from femdem_rve.engine import run_steps
from femdem_rve.packing import make_state
from femdem_rve.params import DemParams
from femdem_rve.stress import love_weber, piola


def test_single_contact_closed_form():
    # discs of radius 1 mm, centres 1.9 mm apart along x: F_n = kn (2 R - d) pushes apart;
    # tension-positive sigma_xx = -F_n d / A, all other components 0
    p = DemParams(kn=1e6, viscous=False)
    side = 0.05
    s = np.array([[0.5, 0.5], [0.5 + 1.9e-3 / side, 0.5]])
    st = make_state(np.array([1e-3, 1e-3]), s, np.eye(2) * side, p)
    run_steps(st, p, n_total=1)
    d = np.linalg.norm(st.h @ (st.s[1] - st.s[0]))
    fn = 1e6 * (2e-3 - d)
    expect = np.array([[-fn * d / side ** 2, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(st.sigma, expect, rtol=1e-12, atol=1e-9 * abs(expect[0, 0]))
    assert st.sigma[0, 0] < 0.0                       # compression is negative


def test_in_loop_stress_equals_love_weber(packed):
    lw = love_weber(packed.s, packed.h, packed.pi, packed.pj, packed.img, packed.fs,
                    packed.fn, packed.radius)
    assert np.max(np.abs(lw - packed.sigma)) <= 1e-12 * np.max(np.abs(packed.sigma))


def test_piola_of_rotation():
    sigma = np.array([[-2.0, 0.5], [0.5, -1.0]])
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -s], [s, c]])
    # P = J sigma F^-T with F = R and sigma rotated: P = R sigma0
    np.testing.assert_allclose(piola(R @ sigma @ R.T, R), R @ sigma, rtol=1e-14)
