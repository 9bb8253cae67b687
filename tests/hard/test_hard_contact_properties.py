"""Case 11: property-based tests (hypothesis) of the contact law and the stress homogenisation.

Random valid two-disc contacts (radii, overlap, orientation, velocities, stored tangential force,
stiffness, friction, bonds) against invariants that must hold for every input:

* Newton's third law: the forces on the two discs sum to zero, the torques balance the moment;
* objectivity: rotating the cell and the velocities rotates the forces; the scalars do not change;
* the Coulomb bound ``|F_s| <= F_s,max + F_n tan(mu)`` (F_s,max the bond's cohesion if bonded);
* over a closed cycle of relative displacement (no rotation of the contact) a frictional contact
  never gives out more work than it received (``W = sum f . du >= -tol``);
* Love-Weber: the stress of random contact forces equals ``-(1/A) sum f (x) l``, rotates as
  ``R sigma R^T`` with the cell, and is symmetric for central forces.
"""
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from femdem_rve.contact_law import contact_forces
from femdem_rve.kernel_bundles import CellLaw, CellState, Contacts
from femdem_rve.stress import love_weber

SIDE = 0.02  # m, the square cell (large against the discs: no periodic self-contact)
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)


def rot(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def pair(r1, r2, gap_frac, theta, h=None):
    """Reduced positions (2, 2) of two discs whose centre distance is (1 - gap_frac)(r1 + r2)."""
    h = np.eye(2) * SIDE if h is None else h
    d = (1.0 - gap_frac) * (r1 + r2)
    x0 = h @ np.array([0.5, 0.5])
    x1 = x0 + d * np.array([math.cos(theta), math.sin(theta)])
    return np.linalg.solve(h, np.stack([x0, x1]).T).T


def call(s, u, omega, radius, h, fs0, kn, ks_kn, mu_deg, *, bonded=None, coh=0.0, ten=0.0, dt=1e-6,
         zeta=None, mass=None):
    """One evaluation of the contact kernel on the single contact (0, 1); returns f, torque, fs, fn."""
    mass = np.full(2, 1e-2) if mass is None else mass
    pi = np.array([0], np.int32); pj = np.array([1], np.int32); img = np.zeros((1, 2), np.int32)
    fs = np.array([fs0], float); fn = np.zeros(1)
    f = np.zeros((2, 2)); torque = np.zeros(2); out = np.zeros(8)
    bo = None if bonded is None else np.array([1 if bonded else 0], np.uint8)
    cell = CellState(s, u, np.zeros(2), omega, radius, mass, np.ones(2), f, torque, s.copy(), h, h.copy())
    law = CellLaw(kn, 1.0, ks_kn, math.tan(math.radians(mu_deg)), coh, ten, 0.0, 0.0, 0.0, zeta, None)
    contact_forces(cell, Contacts(pi, pj, img, fs, fn, bo, None), 1, law, np.zeros((2, 2)), dt, out, True)
    return f, torque, fs[0], fn[0], (None if bo is None else int(bo[0]))


radii = st.floats(0.5e-3, 2e-3)
gaps = st.floats(-0.02, 0.02)  # negative: overlapping; positive: a gap (bonded contacts only)
angles = st.floats(-math.pi, math.pi)
speeds = st.floats(-0.05, 0.05)
kns = st.floats(1e5, 1e9)
ratios = st.floats(0.0, 2.0)
frictions = st.floats(0.0, 89.0)


@SETTINGS
@given(r1=radii, r2=radii, gap=gaps, th=angles, kn=kns, ks_kn=ratios, mu=frictions,
       v=st.lists(speeds, min_size=6, max_size=6), fs0=st.floats(-50.0, 50.0), bonded=st.booleans(),
       coh=st.floats(0.0, 1e6), viscous=st.booleans())
def test_newton_third_law_and_coulomb_bound(r1, r2, gap, th, kn, ks_kn, mu, v, fs0, bonded, coh, viscous):
    radius = np.array([r1, r2])
    s = pair(r1, r2, -abs(gap) if not bonded else gap, th)
    u = np.array([[v[0], v[1]], [v[2], v[3]]])
    omega = np.array([v[4], v[5]]) * 100.0
    f, torque, fs, fn, b = call(s, u, omega, radius, np.eye(2) * SIDE, fs0, kn, ks_kn, mu, bonded=bonded,
                                coh=coh, ten=coh, zeta=1.0 if viscous else None)
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(torque))
    # Newton's third law: forces opposite; the moment of the pair about disc 0 is balanced by torques
    assert np.allclose(f[0], -f[1], rtol=0, atol=1e-12 * (1 + np.abs(f).max()))
    l = SIDE * (s[1] - s[0])
    moment = l[0] * f[1, 1] - l[1] * f[1, 0]
    assert abs(moment + torque.sum()) <= 1e-9 * (1.0 + abs(moment) + np.abs(torque).sum())
    # Coulomb: |F_s| <= F_s,max + F_n,el tan(mu) (F_s,max = cohesion 2 min(R) while bonded)
    d = np.linalg.norm(l)
    fn_el = kn * (r1 + r2 - d)
    limit = max(fn_el * math.tan(math.radians(mu)) + (coh * 2 * min(r1, r2) if b else 0.0), 0.0)
    assert abs(fs) <= limit * (1 + 1e-12) + 1e-12


@SETTINGS
@given(r1=radii, r2=radii, gap=st.floats(0.001, 0.02), th=angles, kn=kns, ks_kn=ratios, mu=frictions,
       v=st.lists(speeds, min_size=4, max_size=4), fs0=st.floats(-5.0, 5.0), alpha=angles)
def test_contact_forces_are_objective(r1, r2, gap, th, kn, ks_kn, mu, v, fs0, alpha):
    radius = np.array([r1, r2])
    h = np.eye(2) * SIDE
    s = pair(r1, r2, -gap, th)
    u = np.array([[v[0], v[1]], [v[2], v[3]]])
    R = rot(alpha)
    f, tq, fs, fn, _ = call(s, u, np.zeros(2), radius, h, fs0, kn, ks_kn, mu)
    f2, tq2, fs2, fn2, _ = call(s, u @ R.T, np.zeros(2), radius, R @ h, fs0, kn, ks_kn, mu)
    scale = 1e-9 * (1.0 + np.abs(f).max())
    assert np.allclose(f2, f @ R.T, rtol=0, atol=scale)
    assert abs(fn2 - fn) <= scale and abs(fs2 - fs) <= scale
    assert np.allclose(tq2, tq, rtol=0, atol=scale * 1e-2)


@given(r=radii, kn=kns, ks_kn=st.floats(0.05, 2.0), mu=st.floats(1.0, 60.0), th=angles,
       path=st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=3, max_size=6),
       amp_t=st.floats(0.0, 0.05), amp_n=st.floats(0.0, 0.005))
@SETTINGS
def test_no_energy_created_over_a_closed_cycle(r, kn, ks_kn, mu, th, path, amp_t, amp_n):
    """Drive disc 1 through a closed polygon of (normal, tangential) relative displacements around
    an overlapped start (``amp`` relative to r, overlap 1 % of 2r kept positive), without rotating
    the contact; the work put into the contact must be >= 0 (elastic returns, slip dissipates)."""
    radius = np.array([r, r])
    h = np.eye(2) * SIDE
    n = np.array([math.cos(th), math.sin(th)]); t = np.array([-n[1], n[0]])
    x0 = SIDE * 0.5 * np.ones(2)
    d0 = 2 * r * 0.99
    pts = [(0.0, 0.0)] + [(amp_n * 2 * r * a, amp_t * 2 * r * b) for a, b in path] + [(0.0, 0.0)]
    dt = 1e-6
    fs, work, sumsq, f_old, x_old = 0.0, 0.0, 0.0, None, None
    for (a0, b0), (a1, b1) in zip(pts[:-1], pts[1:]):
        for k in range(1, 21):  # 20 sub-steps per leg
            w = k / 20
            dn = a0 + w * (a1 - a0); dtg = b0 + w * (b1 - b0)
            x1 = x0 + (d0 + dn) * n + dtg * t
            if x_old is None:  # the start: already overlapped, so already loaded
                x_old = x0 + d0 * n
                s0 = np.stack([x0, x_old]) / SIDE
                f_old = call(s0, np.zeros((2, 2)), np.zeros(2), radius, h, 0.0, kn, ks_kn, mu, dt=dt)[0][1]
            u1 = (x1 - x_old) / dt
            s = np.stack([x0, x1]) / SIDE
            # the kernel measures the tangential increment from the velocity over dt
            f, _, fs, _, _ = call(s, np.stack([np.zeros(2), u1]), np.zeros(2), radius, h, fs, kn, ks_kn, mu, dt=dt)
            work += 0.5 * (f_old + f[1]) @ (x1 - x_old)
            sumsq += float((x1 - x_old) @ (x1 - x_old))
            f_old, x_old = f[1], x1
    # work done BY the driver ON disc 1 is -f.dx (f is the force on disc 1): must be >= 0, up to the
    # O(dx^2) splitting error of the explicit stick/slip update against the trapezoidal work sum,
    # bounded by (kn + ks) sum |dx|^2 (-> 0 as the sub-steps are refined)
    tol = (1.0 + ks_kn) * kn * sumsq
    assert -work >= -tol, (work, tol)


@SETTINGS
@given(n=st.integers(3, 8), seed=st.integers(0, 10_000), alpha=angles, central=st.booleans())
def test_love_weber_stress_sum_rotation_and_symmetry(n, seed, alpha, central):
    rng = np.random.default_rng(seed)
    h = np.array([[SIDE, 0.002], [0.001, SIDE]])
    s = rng.random((n, 2))
    radius = rng.uniform(0.5e-3, 2e-3, n)
    m = n
    pi = rng.integers(0, n, m).astype(np.int32)
    pj = ((pi + 1 + rng.integers(0, n - 1, m)) % n).astype(np.int32)
    img = rng.integers(-1, 2, (m, 2)).astype(np.int32)
    fn = rng.uniform(-10, 100, m)
    fs = np.zeros(m) if central else rng.uniform(-30, 30, m)
    sig = love_weber(s, h, pi, pj, img, fs, fn, radius)
    # the defining sum
    ref = np.zeros((2, 2))
    for c in range(m):
        l = h @ (s[pj[c]] - s[pi[c]] + img[c])
        nn = l / np.linalg.norm(l); tt = np.array([-nn[1], nn[0]])
        ref += np.outer(fn[c] * nn + fs[c] * tt, l)
    ref /= -abs(np.linalg.det(h))
    tol = 1e-12 * (1 + np.abs(ref).max())
    assert np.allclose(sig, ref, rtol=0, atol=tol)
    R = rot(alpha)
    assert np.allclose(love_weber(s, R @ h, pi, pj, img, fs, fn, radius), R @ sig @ R.T, rtol=0, atol=tol)
    if central:
        assert np.allclose(sig, sig.T, rtol=0, atol=tol)
