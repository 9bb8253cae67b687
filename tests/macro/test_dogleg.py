"""Powell's dogleg on a Broyden model (fe/dogleg.py): the model's algebra against dense linear
algebra, the dogleg path's defining properties, and a two-unknown nonlinear system solved by the
accept / reject loop."""
import numpy as np
import pytest
import scipy.sparse as sp

from femdem_macro.fe.dogleg import SecantModel, dogleg, ratio_and_radius
from femdem_macro.fe.linsolve import BandLU

RNG = np.random.default_rng(7)


def model_of(K):
    return SecantModel(sp.csr_matrix(K), BandLU(sp.csr_matrix(K)))


def test_secant_condition_and_consistent_solve_matvec_rmatvec():
    n = 6
    K = np.diag(np.linspace(1.0, 5.0, n)) + 0.1 * RNG.normal(size=(n, n))
    m = model_of(K)
    J = K.copy()
    for _ in range(3):
        s, y = RNG.normal(size=n), RNG.normal(size=n)
        m.update(s, y)
        J = J + np.outer(y - J @ s, s) / (s @ s)
        assert np.allclose(m.matvec(s), y, rtol=0, atol=1e-12)  # J₊ s = y
    b = RNG.normal(size=n)
    assert np.allclose(m.matvec(m.solve(b)), b, atol=1e-10)
    assert np.allclose(m.matvec(b), J @ b, atol=1e-12)
    assert np.allclose(m.rmatvec(b), J.T @ b, atol=1e-12)


@pytest.mark.parametrize("radius", [10.0, 0.5, 0.05])
def test_dogleg_step(radius):
    """Inside the region: the Newton step. Otherwise on the boundary, with a model value no larger
    than the Cauchy point's (the steepest-descent minimiser within the region)."""
    K = np.array([[4.0, 1.0], [0.5, 1.0]])
    R = np.array([1.0, -2.0])
    m = model_of(K)
    d, r2 = dogleg(m, R, radius)
    dn = np.linalg.solve(K, -R)
    assert np.isclose(r2, np.sum((R + K @ d) ** 2))
    if np.linalg.norm(dn) <= radius:
        assert np.allclose(d, dn)
    else:
        assert np.isclose(np.linalg.norm(d), radius, rtol=1e-12)
        g = -K.T @ R
        t = min((g @ g) / np.sum((K @ g) ** 2), radius / np.linalg.norm(g))
        assert r2 <= np.sum((R + K @ (t * g)) ** 2) * (1 + 1e-12)


def test_ratio_and_radius():
    assert ratio_and_radius(1.0, 0.1, 0.1, 1.0, 1.0) == (True, 2.0)      # as predicted: grow
    assert ratio_and_radius(1.0, 0.9, 0.1, 1.0, 1.0) == (True, 0.5)      # ρ = 1/9: accept, shrink
    assert ratio_and_radius(1.0, 1.5, 0.1, 1.0, 1.0) == (False, 0.5)     # worse: reject
    assert ratio_and_radius(1.0, np.nan, 0.1, 1.0, 1.0) == (False, 0.5)


def test_solves_a_nonlinear_system_newton_overshoots():
    """R(x) = (atan(x₀) + 0.1 x₁, x₁ − 0.5 x₀) from x = (3, 0) with the Jacobian of the start only:
    plain Newton on that fixed matrix overshoots (atan is flat there), the dogleg loop converges to the
    root (0, 0) to 1e-10 within 40 trials."""
    def R(x):
        return np.array([np.arctan(x[0]) + 0.1 * x[1], x[1] - 0.5 * x[0]])
    x = np.array([3.0, 0.0])
    J0 = np.array([[1 / (1 + x[0] ** 2), 0.1], [-0.5, 1.0]])
    m, r, radius = model_of(J0), R(x), 1.0
    for _ in range(40):
        d, r2m = dogleg(m, r, radius)
        rt = R(x + d)
        m.update(d, rt - r)
        ok, radius = ratio_and_radius(r @ r, rt @ rt, r2m, np.linalg.norm(d), radius)
        if ok:
            x, r = x + d, rt
        if np.linalg.norm(r) < 1e-10:
            break
    assert np.linalg.norm(r) < 1e-10 and np.abs(x).max() < 1e-9
