"""Newton–Raphson: quadratic convergence, numerical tangents, modified Newton, line search, criteria."""
import numpy as np
import pytest

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, fixed, rectangle, run
from femdem_macro.materials import NeoHookeCompressible, NumericalTangent

from macro_helpers import LAMBDA, MU, convergence_rates


def shear_block(material, element="quad8", newton=None, dt=1.0, order=None):
    mesh = rectangle(1.0, 1.0, 4, 4, element)
    bcs = fixed("bottom") + [DisplacementBC("top", 0, 0.15), DisplacementBC("top", 1, -0.2)]
    return Problem(mesh, material, bcs, quadrature_order=order,
                   newton=newton or NewtonSettings(rtol=1e-14, atol=1e-8, max_iter=30),
                   stepping=SteppingSettings(dt=dt, dt_max=dt))


@pytest.mark.parametrize("element,order", [("quad4", 2), ("quad8", 2), ("quad8", 3)])
def test_quadratic_convergence_with_exact_tangent(element, order):
    """Rate log(r_k+1/r_k)/log(r_k/r_k-1) of the last iterations above the round-off floor.

    The floor of ‖R_f‖ is ~1e-9 N here (1e-14 of the reactions, ~1e5 N); residuals below
    1e-6 N (1e-12 μ·m) are excluded. Two steps of a 4×4 sheared block (u_top = (0.15, −0.2) m).
    """
    res = run(shear_block(NeoHookeCompressible(LAMBDA, MU), element, order=order, dt=0.5))
    assert res.completed and len(res.steps) == 2
    for step in res.steps:
        r = np.array(step.newton["residuals"])
        rates = convergence_rates(r[r > 1e-12 * MU])
        assert rates.size >= 1
        assert rates[-1] >= 1.8, (r, rates)


def test_numerical_tangent_same_solution():
    exact = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.5))
    fwd = run(shear_block(NumericalTangent(NeoHookeCompressible(LAMBDA, MU), 2e-5, "forward"), dt=0.5))
    cen = run(shear_block(NumericalTangent(NeoHookeCompressible(LAMBDA, MU), 1e-5, "central"), dt=0.5))
    for other in (fwd, cen):
        assert other.completed
        scale = np.abs(exact.steps[-1].u).max()
        assert np.abs(other.steps[-1].u - exact.steps[-1].u).max() < 1e-10 * scale
        assert np.abs(other.steps[-1].reactions["top"] - exact.steps[-1].reactions["top"]).max() < 1e-8 * np.abs(
            exact.steps[-1].reactions["top"]).max()
    # forward difference converges linearly (rate ~1) but central stays ~quadratic
    assert sum(s.newton["iterations"] for s in cen.steps) <= sum(s.newton["iterations"] for s in fwd.steps)


def test_modified_newton_converges_to_same_solution():
    exact = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25))
    mod = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25,
                          newton=NewtonSettings(rtol=1e-12, atol=1e-8, max_iter=200, modified=True, refresh=5)))
    assert mod.completed
    assert np.abs(mod.steps[-1].u - exact.steps[-1].u).max() < 1e-8
    assert sum(s.newton["iterations"] for s in mod.steps) > sum(s.newton["iterations"] for s in exact.steps)


def test_line_search_and_other_criteria():
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.5))
    for newton in (
        NewtonSettings(line_search=True, rtol=1e-12, atol=1e-8),
        NewtonSettings(criteria=("energy",), etol=1e-24),
        NewtonSettings(criteria=("displacement",), utol=1e-12),
        NewtonSettings(criteria=("residual", "energy", "displacement"), rtol=1e-10, etol=1e-20, utol=1e-10),
    ):
        res = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.5, newton=newton))
        assert res.completed
        assert np.abs(res.steps[-1].u - ref.steps[-1].u).max() < 1e-9


def test_max_iter_failure_is_reported():
    pr = shear_block(NeoHookeCompressible(LAMBDA, MU), newton=NewtonSettings(rtol=1e-14, atol=0.0, max_iter=2))
    pr.stepping = SteppingSettings(dt=1.0, dt_min=0.1)
    res = run(pr)
    assert not res.completed
    assert "no convergence in 2 iterations" in res.stop["reason"]
    assert res.stop["attempts"] and all(len(a["residuals"]) == 2 for a in res.stop["attempts"])


class CallCounter:
    """Wraps a material and records (n_points, tangent) of every evaluate call."""

    def __init__(self, material):
        self.material, self.calls = material, []

    def initial_state(self, n):
        return self.material.initial_state(n)

    def commit(self, s):
        return self.material.commit(s)

    def evaluate(self, F, state, *, tangent=True):
        self.calls.append((F.shape[0], tangent))
        r = self.material.evaluate(F, state, tangent=tangent)
        r.diagnostics["wall_time"] = 0.5
        return r


def test_one_material_call_per_iteration_tangent_supplied_vs_numerical():
    """Tangent supplied by the material: one call of n_gp points per iteration; numerical tangent:
    one call of 5·n_gp points per iteration (base + 4 perturbations in ONE batch)."""
    own = CallCounter(NeoHookeCompressible(LAMBDA, MU))
    res = run(shear_block(own, dt=0.5))
    n_gp = 16 * 4
    iters = sum(s.newton["iterations"] for s in res.steps)
    assert len(own.calls) == 1 + iters  # + the initial evaluation at F = I
    assert all(c == (n_gp, True) for c in own.calls)
    assert res.steps[0].newton["material_calls"] == res.steps[0].newton["iterations"]
    assert res.steps[0].newton["material_diagnostics"]["wall_time"] == 0.5 * res.steps[0].newton["iterations"]
    box = CallCounter(NeoHookeCompressible(LAMBDA, MU))
    res_n = run(shear_block(NumericalTangent(box), dt=0.5))
    iters_n = sum(s.newton["iterations"] for s in res_n.steps)
    assert len(box.calls) == 1 + iters_n
    assert all(c == (5 * n_gp, False) for c in box.calls)


def test_dense_and_sparse_solvers_agree():
    pr = shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.5)
    dense = pr.system()
    assert dense.partition.free.size <= dense.dense_limit
    sparse = pr.system()
    sparse.dense_limit = 0
    a, b = run(pr, system=dense), run(pr, system=sparse)
    assert np.abs(a.steps[-1].u - b.steps[-1].u).max() < 1e-12
    assert [s.newton["iterations"] for s in a.steps] == [s.newton["iterations"] for s in b.steps]


def test_singular_tangent_is_a_failed_step_not_a_crash():
    """No Dirichlet condition at all: K_ff is singular (rigid-body modes) -> clear stop report."""
    mesh = rectangle(1.0, 1.0, 1, 1, "quad4")
    from femdem_macro.fe import Pressure

    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), [], [Pressure("top", 1e5)],
                      stepping=SteppingSettings(dt=0.5, dt_min=0.2)))
    assert not res.completed and "singular" in res.stop["reason"]
