"""Analytic materials: tangents against finite differences, the numerical-tangent wrapper, history."""
import numpy as np
import pytest

from femdem_macro.materials import (
    DamageStVenantKirchhoff,
    LinearElasticSmallStrain,
    Material,
    NeoHookeCompressible,
    NumericalTangent,
    StVenantKirchhoff,
)

from macro_helpers import LAMBDA, MU, fd_tangent

RNG = np.random.default_rng(7)
F_BATCH = np.eye(2) + 0.25 * RNG.uniform(-1, 1, (20, 2, 2))




MATERIALS = [
    StVenantKirchhoff(LAMBDA, MU),
    NeoHookeCompressible(LAMBDA, MU),
    LinearElasticSmallStrain(LAMBDA, MU),
    DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.01, kappa_f=0.05),
]


@pytest.mark.parametrize("material", MATERIALS, ids=lambda m: type(m).__name__)
def test_tangent_against_finite_difference(material):
    assert isinstance(material, Material)
    state = material.initial_state(F_BATCH.shape[0])
    r = material.evaluate(F_BATCH, state)
    A_fd = fd_tangent(material, F_BATCH, state)
    err = np.abs(r.A - A_fd).max() / np.abs(r.A).max()
    assert err < 1e-8, err
    assert r.state.F is not state.F and np.array_equal(r.state.F, F_BATCH)


def test_damage_tangent_while_unloading():
    m = DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.01, kappa_f=0.05)
    st = m.initial_state(F_BATCH.shape[0])
    st.fields["kappa"][:] = 0.5  # far above every eta of F_BATCH: elastic unloading with d(0.5)
    r = m.evaluate(F_BATCH, st)
    d, _ = m.damage(np.array([0.5]))
    assert np.allclose(r.diagnostics["damage"], d[0], rtol=0, atol=1e-15)
    assert np.abs(r.A - fd_tangent(m, F_BATCH, st)).max() / np.abs(r.A).max() < 1e-8
    # and the unloading tangent is the secant one: (1 - d) A_SVK
    svk = StVenantKirchhoff(LAMBDA, MU).evaluate(F_BATCH, st).A
    assert np.abs(r.A - (1 - d[0]) * svk).max() < 1e-9 * np.abs(svk).max()


def test_neo_hooke_reference_and_cauchy():
    m = NeoHookeCompressible(LAMBDA, MU)
    r = m.evaluate(np.eye(2)[None], m.initial_state(1))
    assert np.abs(r.P).max() == 0.0
    # at F = I, A = small-strain isotropic elasticity
    lin = LinearElasticSmallStrain(LAMBDA, MU).evaluate(np.eye(2)[None], m.initial_state(1))
    assert np.abs(r.A - lin.A).max() < 1e-9 * MU


def test_damage_unloading_known_answer_and_no_history_in_trial():
    m = DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.01, kappa_f=0.05)
    st = m.initial_state(1)
    F1 = np.array([[[1.05, 0.0], [0.0, 1.0]]])
    r1 = m.evaluate(F1, st)
    E1 = 0.5 * (F1[0].T @ F1[0] - np.eye(2))
    eta1 = np.linalg.norm(E1)
    d1 = 1 - 0.01 / eta1 * np.exp(-(eta1 - 0.01) / 0.05)
    assert abs(r1.diagnostics["damage"][0] - d1) < 1e-14
    assert st.fields["kappa"][0] == 0.01  # evaluate does not touch the committed state
    st1 = m.commit(r1.state)
    F2 = np.array([[[1.008, 0.0], [0.0, 1.0]]])  # eta(F2) < kappa0
    r2 = m.evaluate(F2, st1)
    E2 = 0.5 * (F2[0].T @ F2[0] - np.eye(2))
    S0 = LAMBDA * np.trace(E2) * np.eye(2) + 2 * MU * E2
    assert np.abs(r2.P[0] - (1 - d1) * F2[0] @ S0).max() < 1e-9 * MU
    # unloading from the virgin state would give no damage
    assert np.abs(m.evaluate(F2, st).P[0] - F2[0] @ S0).max() < 1e-9 * MU


class CountingBlackBox:
    """Wraps a material; P only; counts calls and points."""

    def __init__(self, material):
        self.material, self.calls, self.points = material, 0, []

    def initial_state(self, n):
        return self.material.initial_state(n)

    def commit(self, s):
        return self.material.commit(s)

    def evaluate(self, F, state, *, tangent=True):
        assert not tangent
        self.calls += 1
        self.points.append(F.shape[0])
        r = self.material.evaluate(F, state, tangent=False)
        r.diagnostics["wall_time"] = 0.0
        return r


@pytest.mark.parametrize("scheme,per_point", [("forward", 5), ("central", 9)])
def test_numerical_tangent_is_one_batch_call(scheme, per_point):
    box = CountingBlackBox(DamageStVenantKirchhoff(LAMBDA, MU, 0.01, 0.05))
    nt = NumericalTangent(box, scheme=scheme)
    n = F_BATCH.shape[0]
    st = nt.initial_state(n)
    r = nt.evaluate(F_BATCH, st)
    assert box.calls == 1 and box.points == [per_point * n]
    assert r.diagnostics["n_evaluations"] == per_point * n
    assert r.P.shape == (n, 2, 2) and r.A.shape == (n, 2, 2, 2, 2) and r.state.n_points == n
    exact = box.material.evaluate(F_BATCH, st)
    assert np.array_equal(r.P, exact.P)
    assert np.array_equal(r.state.fields["kappa"], exact.state.fields["kappa"])
    tol = 1e-3 if scheme == "forward" else 1e-6
    assert np.abs(r.A - exact.A).max() / np.abs(exact.A).max() < tol
    # A=None path: tangent=False passes straight through with n points
    r0 = nt.evaluate(F_BATCH, st, tangent=False)
    assert r0.A is None and box.points[-1] == n


def test_numerical_tangent_propagates_non_convergence():
    class Failing(CountingBlackBox):
        def evaluate(self, F, state, *, tangent=True):
            r = super().evaluate(F, state, tangent=tangent)
            r.diagnostics["converged"] = F[:, 0, 0] < 1.0 + 1e-3 + 1e-9  # perturbed F00 > threshold fails
            return r

    nt = NumericalTangent(Failing(NeoHookeCompressible(LAMBDA, MU)), epsilon=2e-5)
    F = np.array([np.eye(2), np.eye(2) + np.diag([1e-3, 0.0])])  # the second point's +e00 perturbation fails
    r = nt.evaluate(F, nt.initial_state(2))
    assert r.converged.tolist() == [True, False]


def tangent_errors(scheme, eps_values, F=None):
    m = NeoHookeCompressible(LAMBDA, MU)
    F = F_BATCH if F is None else F
    st = m.initial_state(F.shape[0])
    exact = m.evaluate(F, st).A
    out = []
    for eps in eps_values:
        A = NumericalTangent(m, eps, scheme).evaluate(F, st).A
        out.append(np.linalg.norm(A - exact) / np.linalg.norm(exact))
    return np.array(out)


def test_tangent_error_vs_epsilon_V_shape():
    eps = np.logspace(-9, -2, 15)
    fwd, cen = tangent_errors("forward", eps), tangent_errors("central", eps)
    # truncation branch: slope 1 (forward), 2 (central)
    sel = eps >= 1e-4
    slope_f = np.polyfit(np.log(eps[sel]), np.log(fwd[sel]), 1)[0]
    sel_c = eps >= 1e-3
    slope_c = np.polyfit(np.log(eps[sel_c]), np.log(cen[sel_c]), 1)[0]
    assert 0.9 < slope_f < 1.1, slope_f
    assert 1.8 < slope_c < 2.2, slope_c
    # round-off branch: error grows again as eps -> 1e-9 (V shape), slope about -1
    for e in (fwd, cen):
        k = np.argmin(e)
        assert 0 < k < eps.size - 1
        assert e[0] > 3 * e[k]
    sel_r = eps <= 1e-8
    assert np.polyfit(np.log(eps[sel_r]), np.log(fwd[sel_r]), 1)[0] < -0.5
    assert cen.min() < 1e-8 and fwd.min() < 1e-6
    # the paper's eps = 2e-5 with the forward difference
    assert tangent_errors("forward", [2e-5])[0] < 1e-4


@pytest.mark.parametrize("scheme", ["forward", "central"])
def test_the_one_finite_difference_is_the_stack_of_eq_6(scheme):
    """perturbed_stack / tangent_from_stack (used by NumericalTangent and the RVE material's jobs):
    row 1 + 4 i_s + (2k + L) of the stack is F + s ε e_k⊗e_L, and A is eq. 6 (forward) or its central
    form written out per component."""
    from femdem_macro.materials.numerical_tangent import perturbed_stack, stack_size, tangent_from_stack

    m = NeoHookeCompressible(LAMBDA, MU)
    F, eps = F_BATCH[:3], 1e-6
    stack = perturbed_stack(F, eps, scheme)
    k = stack_size(scheme)
    assert stack.shape == (3, k, 2, 2) and k == (5 if scheme == "forward" else 9)
    assert np.array_equal(stack[:, 0], F) and np.array_equal(perturbed_stack(F, eps, None), F[:, None])
    signs = (1.0,) if scheme == "forward" else (1.0, -1.0)
    P = m.evaluate(stack.reshape(-1, 2, 2), m.initial_state(3 * k), tangent=False).P.reshape(3, k, 2, 2)
    A = tangent_from_stack(P, eps, scheme)
    for i_s, s in enumerate(signs):
        for kk in range(2):
            for L in range(2):
                E = np.zeros((2, 2))
                E[kk, L] = s * eps
                assert np.array_equal(stack[:, 1 + 4 * i_s + 2 * kk + L], F + E)
    for kk in range(2):
        for L in range(2):
            m_ = 2 * kk + L
            want = ((P[:, 1 + m_] - P[:, 0]) / eps if scheme == "forward"
                    else (P[:, 1 + m_] - P[:, 5 + m_]) / (2 * eps))
            assert np.array_equal(A[:, :, :, kk, L], want)
    exact = m.evaluate(F, m.initial_state(3)).A
    assert np.abs(A - exact).max() / np.abs(exact).max() < (1e-4 if scheme == "forward" else 1e-7)
    nt = NumericalTangent(m, eps, scheme).evaluate(F, m.initial_state(3))
    assert np.array_equal(nt.A, A) and np.array_equal(nt.P, P[:, 0])
