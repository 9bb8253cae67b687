"""Newton options for RVE materials: tangent once per step, the step-increment criterion, the
stiff-tangent fallback when iterations stall, and the reasons of cut attempts in the step records."""
import numpy as np

from femdem_macro.fe import NewtonSettings, run
from femdem_macro.materials import MaterialResponse, NeoHookeCompressible

from macro_helpers import LAMBDA, MU
from test_macro_newton import shear_block


class Tracked:
    """Neo-Hooke that returns A only when asked, counts tangent requests and can report a wrong
    (scaled) tangent as its own A with the exact one in ``diagnostics["A_network"]``."""

    def __init__(self, soft: float = 1.0):
        self.inner = NeoHookeCompressible(LAMBDA, MU)
        self.soft = soft
        self.tangent_calls = 0
        self.calls = 0

    def initial_state(self, n):
        return self.inner.initial_state(n)

    def commit(self, s):
        return self.inner.commit(s)

    def evaluate(self, F, state, *, tangent=True):
        self.calls += 1
        r = self.inner.evaluate(F, state, tangent=True)
        self.tangent_calls += bool(tangent)
        diag = dict(r.diagnostics, A_network=r.A)
        return MaterialResponse(r.P, self.soft * r.A if tangent else None, r.state, diag)


def test_tangent_once_per_step_same_solution_one_tangent_per_attempt():
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25))
    mat = Tracked()
    res = run(shear_block(mat, dt=0.25, newton=NewtonSettings(rtol=1e-12, atol=1e-8, max_iter=60,
                                                              tangent_update="step")))
    assert res.completed and len(res.steps) == 4
    assert np.abs(res.steps[-1].u - ref.steps[-1].u).max() < 1e-8
    # one tangent at F = I (the run's start) and one per step attempt, none in the later iterations
    assert mat.tangent_calls == 1 + len(res.steps)
    assert mat.calls == 1 + sum(s.newton["iterations"] for s in res.steps)
    assert sum(s.newton["iterations"] for s in res.steps) > sum(s.newton["iterations"] for s in ref.steps)


def test_increment_criterion_bounds_the_last_correction_by_the_step_increment():
    itol = 1e-3
    res = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25,
                          newton=NewtonSettings(criteria=("increment",), itol=itol)))
    assert res.completed
    prev = np.zeros_like(res.steps[0].u)
    for s in res.steps:
        du_last = s.newton["du_norms"][-1]
        assert du_last <= itol * np.linalg.norm(s.u - prev)
        prev = s.u
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25))
    # converged to ~itol of a step's displacement: the end state agrees to that order
    assert np.abs(res.steps[-1].u - ref.steps[-1].u).max() < 10 * itol * np.abs(ref.steps[0].u).max()


def test_fallback_tangent_rescues_a_stalling_iteration():
    # own tangent 0.4 x the exact one: each correction overshoots by 2.5, the error grows by 1.5 per
    # iteration, the step fails; the fallback matrix (the exact tangent) takes over and converges.
    settings = dict(rtol=1e-10, atol=1e-8, max_iter=25, tangent_update="step")
    bad = run(shear_block(Tracked(soft=0.4), dt=0.25, newton=NewtonSettings(**settings)))
    assert not bad.completed
    assert bad.stop["attempts"] and all("no convergence" in a["reason"] or "diverged" in a["reason"]
                                        for a in bad.stop["attempts"])
    good = run(shear_block(Tracked(soft=0.4), dt=0.25, newton=NewtonSettings(fallback=True, **settings)))
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25))
    assert good.completed
    # the first step stalls at its 2nd iteration; the next ones start on the fallback (sticky)
    assert [s.newton["fallback_at"] for s in good.steps] == [2] + [1] * (len(good.steps) - 1)
    assert np.abs(good.steps[-1].u - ref.steps[-1].u).max() < 1e-8
    # the tangent kept for the next predictor is the material's own, not the fallback
    assert all(s.newton["iterations"] < 12 for s in good.steps)


def test_cut_attempts_are_recorded_with_their_reason():
    # max_iter 3 at a tight tolerance: the big first step fails, is cut, then the halves converge
    pr = shear_block(NeoHookeCompressible(LAMBDA, MU), dt=1.0, newton=NewtonSettings(rtol=1e-9, atol=1e-8, max_iter=4))
    pr.stepping.dt_min = 1e-3
    res = run(pr)
    assert res.completed
    cut = [s for s in res.steps if s.newton["cuts"]]
    assert cut
    for s in res.steps:
        fa = s.newton["failed_attempts"]
        assert len(fa) == s.newton["cuts"]
        for a in fa:
            assert a["reason"].startswith("no convergence in 4 iterations") and len(a["residuals"]) == 4
            assert a["t_old"] < a["t_new"]
