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


def _damage_bar(newton, dt=0.02):
    """Uniaxial stress through the peak into softening: a 2 x 2 Q8 unit square of damage SVK,
    rollers left/bottom, top displaced to u_y = 0.04 m (4 %), right face free."""
    from femdem_macro.fe import DisplacementBC, Problem, SteppingSettings, rectangle, roller
    from femdem_macro.materials import DamageStVenantKirchhoff

    mat = DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.005, kappa_f=0.01)
    bcs = roller("left", 0) + roller("bottom", 1) + [DisplacementBC("top", 1, 0.04)]
    return Problem(rectangle(1.0, 1.0, 2, 2, "quad8"), mat, bcs, newton=newton,
                   stepping=SteppingSettings(dt=dt, dt_max=dt, dt_min=1e-4, grow=1.0))


def _uniaxial_stress_P_yy(eyy_nominal):
    """Analytic P_yy of the homogeneous uniaxial-stress state: S_xx = 0 gives
    E_xx = −λ E_yy / (λ + 2μ) whatever the damage, then P_yy = (1 − d(η)) λ_y S⁰_yy."""
    from femdem_macro.materials import DamageStVenantKirchhoff

    mat = DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.005, kappa_f=0.01)
    ly = 1.0 + np.asarray(eyy_nominal)
    Eyy = 0.5 * (ly ** 2 - 1.0)
    Exx = -LAMBDA * Eyy / (LAMBDA + 2 * MU)
    eta = np.hypot(Exx, Eyy)
    d, _ = mat.damage(eta)
    return (1 - d) * ly * (LAMBDA * (Exx + Eyy) + 2 * MU * Eyy)


def test_secant_updates_carry_a_stale_tangent_through_softening():
    # modified Newton keeps the tangent of the last converged state: past the peak it is off in
    # sign in the softening direction and the iteration fails (steps cut until dt_min); Broyden's
    # updates of the same matrix, from the residuals already computed, converge every step.
    settings = dict(rtol=1e-9, atol=1e-9, max_iter=25, modified=True)
    stale = run(_damage_bar(NewtonSettings(**settings)))
    assert not stale.completed
    assert "step below dt_min" in stale.stop["reason"]
    sec = run(_damage_bar(NewtonSettings(secant=True, **settings)))
    assert sec.completed
    P = sec.curve("P_avg", 1, 1)
    eps = np.array([s.t * 0.04 for s in sec.steps])
    k_pk = int(np.argmax(P))
    assert 0 < k_pk < len(P) - 5 and P[-1] < 0.5 * P[k_pk]  # through the peak, well into softening
    # the homogeneous solution, analytically (P_avg = P: every point sees the same F)
    assert np.abs(P - _uniaxial_stress_P_yy(eps)).max() < 1e-6 * P.max()
    # at most 10 iterations with OpenBLAS's SSE/AVX kernels, 11 with its Haswell (FMA) kernels (an
    # AMD EPYC host): Broyden's updates amplify the last bits of the dot products; no step is cut
    its = [s.newton["iterations"] for s in sec.steps]
    assert max(its) <= 12 and sum(s.newton["cuts"] for s in sec.steps) == 0
    # full Newton with the exact tangent: the same curve (to the tolerance), fewer iterations
    full = run(_damage_bar(NewtonSettings(rtol=1e-9, atol=1e-9, max_iter=25)))
    assert np.abs(full.curve("P_avg", 1, 1) - P).max() < 1e-6 * P.max()


def test_secant_is_off_by_default_and_leaves_full_newton_unchanged():
    # default settings: no secant; with it on and the exact tangent, Newton's iterates are unchanged
    # (the tangent is refactorised at every iterate, so no update is ever applied)
    assert NewtonSettings().secant is False
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.5))
    sec = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.5,
                          newton=NewtonSettings(rtol=1e-14, atol=1e-8, max_iter=30, secant=True)))
    assert [s.newton["residuals"] for s in sec.steps] == [s.newton["residuals"] for s in ref.steps]


def test_secant_rescues_a_tangent_too_soft_without_the_fallback():
    # the 0.4 x tangent of test_fallback_tangent_rescues_a_stalling_iteration (that iteration
    # diverges); the secant updates alone converge to the same solution
    settings = dict(rtol=1e-10, atol=1e-8, max_iter=25, tangent_update="step")
    good = run(shear_block(Tracked(soft=0.4), dt=0.25, newton=NewtonSettings(secant=True, **settings)))
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25))
    assert good.completed and len(good.steps) == 4
    assert np.abs(good.steps[-1].u - ref.steps[-1].u).max() < 1e-8
    assert all(s.newton["fallback_at"] is None and s.newton["iterations"] <= 25 for s in good.steps)


def test_max_dF_trust_region_on_the_deformation():
    # the sheared block in one step moves F by ~0.3: with max_dF = 0.1 even the prescribed part
    # does not fit, the attempt fails before any material call and the step is cut; the steps
    # that run never hand the material an F further than 0.1 from the committed one
    assert NewtonSettings().max_dF is None
    mat = Tracked()
    pr = shear_block(mat, dt=1.0, newton=NewtonSettings(rtol=1e-12, atol=1e-8, max_iter=40, max_dF=0.1))
    pr.stepping.dt_min = 1e-3
    res = run(pr)
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=1.0))
    assert res.completed and len(res.steps) > len(ref.steps)
    fa = [a for s in res.steps for a in s.newton["failed_attempts"]]
    assert fa and all(a["reason"].startswith("trial ΔF too large") for a in fa)
    refused = [a for a in fa if "prescribed part alone" in a["reason"]]
    assert refused and all(a["iterations"] == 0 and not a["residuals"] for a in refused)  # no material call
    assert mat.calls == 1 + sum(s.newton["iterations"] for s in res.steps) + sum(a["iterations"] for a in fa)
    F_prev = np.broadcast_to(np.eye(2), res.steps[0].gauss["F"].shape)
    for s in res.steps:
        assert np.abs(s.gauss["F"] - F_prev).max() <= 0.1 + 1e-12
        F_prev = s.gauss["F"]
    assert np.abs(res.steps[-1].u - ref.steps[-1].u).max() < 1e-8
