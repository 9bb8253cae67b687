"""Acoustic tensor: isotropic closed form, constructed loss of ellipticity, detection in a run."""
import numpy as np
import pytest

from femdem_macro.fe import NewtonSettings, Problem, SteppingSettings, acoustic_minimum, det_acoustic, rectangle, run
from femdem_macro.materials import DamageStVenantKirchhoff, LinearElasticSmallStrain, MaterialResponse, MaterialState
from femdem_macro.materials.base import identity_F

from macro_helpers import LAMBDA, MU, affine_bcs


def isotropic_A(n=1):
    m = LinearElasticSmallStrain(LAMBDA, MU)
    return m.evaluate(identity_F(n), m.initial_state(n)).A


def test_isotropic_det_q_independent_of_angle():
    A = isotropic_A(3)
    th = np.linspace(0, np.pi, 37)
    d = det_acoustic(A, th)
    assert np.abs(d / ((LAMBDA + 2 * MU) * MU) - 1).max() < 1e-14
    dmin, _ = acoustic_minimum(A)
    assert np.abs(dmin / ((LAMBDA + 2 * MU) * MU) - 1).max() < 1e-12


def non_elliptic_A(phi, factor):
    """A = C_iso − β a⊗a⊗a⊗a, a = (cos φ, sin φ).

    det Q(n) = μ(λ+2μ) − β s[(λ+2μ) − (λ+μ)s], s = (a·n)², minimal at s* = (λ+2μ)/(2(λ+μ)), i.e.
    θ* = φ ± arccos √s*; ellipticity is lost for β ≥ β_c = 4μ(λ+μ)/(λ+2μ).
    """
    a = np.array([np.cos(phi), np.sin(phi)])
    beta_c = 4 * MU * (LAMBDA + MU) / (LAMBDA + 2 * MU)
    beta = factor * beta_c
    A = isotropic_A(1)[0] - beta * np.einsum("i,j,k,l->ijkl", a, a, a, a)
    s = (LAMBDA + 2 * MU) / (2 * (LAMBDA + MU))
    dmin = MU * (LAMBDA + 2 * MU) - beta * s * ((LAMBDA + 2 * MU) - (LAMBDA + MU) * s)
    angles = np.mod(phi + np.array([1, -1]) * np.arccos(np.sqrt(s)), np.pi)
    return A, dmin, angles


@pytest.mark.parametrize("phi", [0.0, 0.3, 1.2, 2.9])
@pytest.mark.parametrize("factor", [0.5, 1.0, 1.3])
def test_constructed_loss_of_ellipticity_at_analytic_angle(phi, factor):
    A, dmin_exact, angles = non_elliptic_A(phi, factor)
    dmin, th = acoustic_minimum(A[None])
    assert abs(dmin[0] - dmin_exact) < 1e-9 * MU * (LAMBDA + 2 * MU)
    dist = np.abs(np.angle(np.exp(2j * (th[0] - angles)))) / 2  # distance modulo pi
    assert dist.min() < 1e-6
    assert (dmin[0] <= 1e-9 * MU**2) == (factor >= 1.0)


class ConstantTangent:
    """Linear material P = A:(F − I) with a prescribed constant (possibly non-elliptic) A."""

    def __init__(self, A):
        self.A = A

    def initial_state(self, n):
        return MaterialState(identity_F(n))

    def commit(self, s):
        return s

    def evaluate(self, F, state, *, tangent=True):
        P = np.einsum("iJkL,nkL->niJ", self.A, F - np.eye(2))
        A = np.broadcast_to(self.A, (F.shape[0], 2, 2, 2, 2)).copy() if tangent else None
        return MaterialResponse(P, A, MaterialState(F.copy()), {"converged": np.ones(F.shape[0], bool)})


def unit_square():
    mesh = rectangle(1.0, 1.0, 2, 2, "quad8")
    mesh.add_set("boundary", lambda X: (X[:, 0] < 1e-9) | (X[:, 0] > 1 - 1e-9) | (X[:, 1] < 1e-9) | (X[:, 1] > 1 - 1e-9))
    return mesh


def test_run_flags_constructed_loss_at_every_point_with_angle():
    A, dmin_exact, angles = non_elliptic_A(0.3, 1.2)
    res = run(Problem(unit_square(), ConstantTangent(A), affine_bcs("boundary", lambda t: t * np.diag([1e-3, 0.0])),
                      acoustic=True, stepping=SteppingSettings(dt=1.0, dt_max=1.0)))
    g = res.steps[-1].gauss
    assert res.steps[-1].loss_of_ellipticity and g["elliptic_lost"].all()
    assert np.abs(g["det_q_min"] - dmin_exact).max() < 1e-9 * MU**2
    dist = np.abs(np.angle(np.exp(2j * (g["theta"][:, None] - angles[None])))).min(axis=1) / 2
    assert dist.max() < 1e-6
    assert np.allclose(g["indicator"], 1.0)  # constant A: the reference is the same tensor


def test_softening_damage_loses_ellipticity_after_peak():
    """Uniaxial strain with softening damage: elliptic before damage, indicator < 0 after the peak."""
    mat = DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.005, kappa_f=0.005)
    res = run(Problem(unit_square(), mat, affine_bcs("boundary", lambda t: t * np.diag([0.04, 0.0])),
                      acoustic=True, newton=NewtonSettings(rtol=1e-10, atol=1e-6),
                      stepping=SteppingSettings(dt=0.05, dt_max=0.05, grow=1.0)))
    assert res.completed
    P11 = res.curve("P_avg", 0, 0)
    ind = np.array([s.gauss["indicator"].min() for s in res.steps])
    k_peak = int(np.argmax(P11))
    assert 0 < k_peak < len(P11) - 1
    assert not res.steps[0].loss_of_ellipticity and abs(ind[0] - 1) < 0.02  # undamaged, nearly linear
    assert all(s.loss_of_ellipticity for s in res.steps[k_peak + 1:])
    assert ind[-1] < 0
    # uniaxial strain along x: det Q(θ) is even about the x axis, the critical normals are ±θ*
    th = res.steps[-1].gauss["theta"]
    off = np.abs(np.angle(np.exp(2j * th))) / 2
    assert np.ptp(off) < 1e-6 and 0 < off[0] < np.pi / 4


def test_minimum_matches_dense_brute_force_for_random_nonsymmetric_tangents():
    rng = np.random.default_rng(11)
    A = isotropic_A(50) + 0.8 * MU * rng.standard_normal((50, 2, 2, 2, 2))
    dmin, th = acoustic_minimum(A)
    grid = np.linspace(0, np.pi, 20001)
    brute = det_acoustic(A, grid)
    scale = np.abs(brute).max(axis=1)
    assert np.all(dmin <= brute.min(axis=1) + 1e-12 * scale)
    assert np.all(dmin >= brute.min(axis=1) - 1e-7 * scale)  # the grid itself is within ~(π/2e4)² of the minimum
    d_at = det_acoustic(A, th)  # evaluated per point at its own angle
    assert np.allclose(np.diagonal(d_at), dmin, rtol=0, atol=1e-12 * scale.max())
