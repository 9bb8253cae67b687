"""Trial/commit semantics and adaptive stepping."""
import json

import numpy as np

from femdem_macro.fe import (
    NewtonSettings, Problem, Program, SteppingSettings, load_steps, rectangle, run,
)
from femdem_macro.fe.newton import StepOutcome
from femdem_macro.materials import DamageStVenantKirchhoff, NeoHookeCompressible

from macro_helpers import LAMBDA, MU, affine_bcs


class Recorder:
    """Wraps a material: records committed states handed to evaluate and commit calls; can fail."""

    def __init__(self, material, fail=None):
        self.material, self.fail = material, fail
        self.seen, self.commits = [], []

    def initial_state(self, n):
        return self.material.initial_state(n)

    def commit(self, s):
        self.commits.append(s.take(np.arange(s.n_points)))
        return self.material.commit(s)

    def evaluate(self, F, state, *, tangent=True):
        self.seen.append(state.take(np.arange(state.n_points)))
        r = self.material.evaluate(F, state, tangent=tangent)
        if self.fail is not None:
            r.diagnostics["converged"] = ~self.fail(F, state)
        return r


def uniaxial_strain(material, program, stepping, newton=None):
    mesh = rectangle(1.0, 1.0, 2, 2, "quad4")
    mesh.add_set("boundary", lambda X: (X[:, 0] < 1e-9) | (X[:, 0] > 1 - 1e-9) | (X[:, 1] < 1e-9) | (X[:, 1] > 1 - 1e-9))
    e_max = 0.05
    H = lambda t: np.diag([e_max * program(t), 0.0])  # noqa: E731
    return Problem(mesh, material, affine_bcs("boundary", H), stepping=stepping,
                   newton=newton or NewtonSettings(rtol=1e-12, atol=1e-6))


def test_history_material_load_unload_known_answer():
    prog = Program((0.0, 1.0, 2.0), (0.0, 1.0, 0.4))
    mat = DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.01, kappa_f=0.05)
    res = run(uniaxial_strain(mat, prog, SteppingSettings(t_end=2.0, dt=0.25, dt_max=0.25)))
    assert res.completed
    assert any(abs(s.t - 1.0) < 1e-14 for s in res.steps)  # the program's kink is a step end
    E1 = 0.5 * ((1.05) ** 2 - 1)
    d1 = 1 - 0.01 / E1 * np.exp(-(E1 - 0.01) / 0.05)
    F2 = np.diag([1.02, 1.0])
    E2 = 0.5 * (F2.T @ F2 - np.eye(2))
    P_exact = (1 - d1) * F2 @ (LAMBDA * np.trace(E2) * np.eye(2) + 2 * MU * E2)
    assert np.abs(res.steps[-1].gauss["P"] - P_exact).max() < 1e-9 * MU


def test_cut_step_does_not_change_committed_state():
    """The first attempt of step 2 fails at a material point; the retry starts from step 1's state."""
    attempts = {"n": 0}

    def fail(F, state):
        # fail the very first evaluation whose committed state is already damaged (step 2, 1st attempt)
        damaged = state.fields["kappa"] > 0.01 + 1e-12
        if damaged.any() and attempts["n"] == 0:
            attempts["n"] += 1
            return damaged
        return np.zeros(F.shape[0], dtype=bool)

    mat = Recorder(DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.01, kappa_f=0.05), fail)
    res = run(uniaxial_strain(mat, Program(), SteppingSettings(dt=0.5, dt_max=0.5, grow=1.0)))
    assert res.completed
    assert len(mat.commits) == len(res.steps)  # commit only for converged steps
    assert res.steps[1].newton["cuts"] == 1
    k1 = mat.commits[0].fields["kappa"]
    # every evaluation after the cut until the next commit saw exactly step 1's committed kappa
    i_fail = next(i for i, s in enumerate(mat.seen) if np.any(s.fields["kappa"] > 0.01 + 1e-12))
    following = mat.seen[i_fail:]
    n_eval_step2 = sum(1 for s in following if np.array_equal(s.fields["kappa"], k1))
    assert n_eval_step2 >= 2
    assert np.array_equal(following[0].fields["kappa"], k1)
    # the result equals a run without the failure (same final stress)
    ref = run(uniaxial_strain(DamageStVenantKirchhoff(LAMBDA, MU, 0.01, 0.05), Program(),
                              SteppingSettings(dt=0.25, dt_max=0.25, grow=1.0)))
    assert np.abs(res.steps[-1].gauss["P"] - ref.steps[-1].gauss["P"]).max() < 1e-9 * MU


def test_adaptive_cuts_on_large_increments_and_continues():
    """Material 'RVE' that fails when |F − F_committed| > 0.004 while |F − I| < 0.025 (a hard
    stretch of the loading path): steps are cut there, grow after it, and the run completes."""
    def fail(F, state):
        hard = np.abs(F - np.eye(2)).max(axis=(1, 2)) < 0.025
        return hard & (np.abs(F - state.F).max(axis=(1, 2)) > 0.004)

    mat = Recorder(NeoHookeCompressible(LAMBDA, MU), fail)
    res = run(uniaxial_strain(mat, Program(), SteppingSettings(dt=0.5, dt_max=0.5, dt_min=1e-4, grow=2.0,
                                                                 easy_iterations=10)))
    assert res.completed
    assert abs(res.steps[-1].t - 1.0) < 1e-12
    assert sum(s.newton["cuts"] for s in res.steps) >= 3
    t = res.curve("t")
    dts = np.diff(np.concatenate([[0.0], t]))
    hard = t * 0.05 < 0.025
    assert dts[hard].max() * 0.05 <= 0.004 + 1e-12  # accepted increments respected the material limit
    assert dts[~hard].max() >= 2 * dts[hard].max()  # and the step grew after the hard part
    nh = NeoHookeCompressible(LAMBDA, MU)
    P_exact = nh.stress(np.diag([1.05, 1.0])[None], False)[0][0]
    assert np.abs(res.steps[-1].gauss["P"] - P_exact).max() < 1e-9 * MU


def test_adaptive_stops_with_clear_report():
    """Material that cannot go beyond |F − I| = 0.03: stops below dt_min, report names the reason."""
    def fail(F, state):
        return np.abs(F - np.eye(2)).max(axis=(1, 2)) > 0.03

    res = run(uniaxial_strain(Recorder(NeoHookeCompressible(LAMBDA, MU), fail), Program(),
                              SteppingSettings(dt=0.1, dt_min=1e-3)))
    assert not res.completed
    rep = res.stop
    assert "dt_min" in rep["reason"] and "material not converged" in rep["reason"]
    assert rep["t"] <= 0.03 / 0.05 + 1e-12 and rep["t"] > 0.03 / 0.05 - 2e-3
    assert rep["failed_step"] == len(res.steps) + 1
    assert len(rep["attempts"]) >= 2 and all("t_new" in a for a in rep["attempts"])
    json.dumps(res.to_dict())  # the report is plain JSON


def test_load_steps_generator_protocol():
    gen = load_steps(SteppingSettings(t_end=1.0, dt=0.3, dt_max=0.3, grow=1.0), breakpoints=[0.5])
    steps = [next(gen)]
    try:
        while True:
            steps.append(gen.send(StepOutcome(True, "converged", 2)))
    except StopIteration as stop:
        report = stop.value
    assert report.completed
    ends = [b for _, b in steps]
    assert np.allclose(ends, [0.3, 0.5, 0.8, 1.0])


def test_a_restarted_run_reports_its_failed_step_counted_from_the_start():
    """A run continued from a checkpoint after 44 steps that fails on its first step reports step 45."""
    from types import SimpleNamespace

    gen = load_steps(SteppingSettings(t_end=1.0, dt=0.1, dt_min=1e-2), start=(0.4, 0.1), steps_done=44)
    next(gen)
    fail = SimpleNamespace(converged=False, reason="no convergence", residuals=[1.0], iterations=15)
    try:
        while True:
            gen.send(fail)
    except StopIteration as stop:
        rep = stop.value
    assert not rep.completed and rep.t == 0.4 and rep.failed_step == 45


def test_a_failed_attempt_the_material_asks_to_repeat_is_not_cut():
    """``StepOutcome.retry_same`` (a material that changed its model during the attempt): the same
    increment is attempted again; a plain failure after it is cut by ``cut``."""
    from types import SimpleNamespace

    gen = load_steps(SteppingSettings(t_end=1.0, dt=0.2, dt_min=0.01, dt_max=0.2, cut=0.5))
    assert next(gen) == (0.0, 0.2)
    again = SimpleNamespace(converged=False, reason="no convergence", residuals=[1.0], iterations=15, retry_same=True)
    assert gen.send(again) == (0.0, 0.2)
    plain = SimpleNamespace(converged=False, reason="no convergence", residuals=[1.0], iterations=15)
    assert gen.send(plain) == (0.0, 0.1)


def test_a_material_review_bounds_the_next_increment_and_scales_a_refused_one():
    """``StepOutcome.increment_factor`` (a material's review of the step): an accepted step's next
    increment is at most the step's times the factor (growth otherwise), a refused step is repeated at the
    step's times the factor, at most 0.9 of it; without a factor the plain rules hold."""
    from types import SimpleNamespace

    gen = load_steps(SteppingSettings(t_end=1.0, dt=0.1, dt_min=1e-3, dt_max=0.4, grow=2.0, cut=0.5))
    assert next(gen) == (0.0, 0.1)
    ok = dict(converged=True, reason="converged", residuals=[1e-9], iterations=2)
    # grown to 0.2, bounded by 0.1 x 0.5
    assert np.allclose(gen.send(SimpleNamespace(**ok, increment_factor=0.5)), (0.1, 0.15))
    refused = dict(converged=False, reason="refused", residuals=[1e-9], iterations=2)
    assert np.allclose(gen.send(SimpleNamespace(**refused, increment_factor=0.4)), (0.1, 0.12))
    assert np.allclose(gen.send(SimpleNamespace(**refused, increment_factor=3.0)), (0.1, 0.118))  # at most 0.9
    assert np.allclose(gen.send(SimpleNamespace(**ok, increment_factor=None)), (0.118, 0.154))  # grown x2
    assert np.allclose(gen.send(SimpleNamespace(**ok, increment_factor=10.0)), (0.154, 0.226))


def test_program_breakpoints_are_its_kinks():
    """Steps end on the kinks of a program only: a held (constant) condition adds none, so a CMOD
    program running past t = 1 is not cut into a sliver step there (the beam's step 43 was, and the
    lag-bounded increment after it restarted from the sliver)."""
    assert Program().breakpoints.tolist() == [0.0, 1.0]  # the ramp: constant after t = 1
    assert Program((0.0, 1.0), (1.0, 1.0)).breakpoints.tolist() == [0.0]  # held
    assert Program((0.0, 1.0, 3.0), (0.0, 1.0, 3.0)).breakpoints.tolist() == [0.0, 3.0]  # one ramp, held after 3
    assert Program((0.0, 1.0, 2.0), (0.0, 1.0, 0.4)).breakpoints.tolist() == [0.0, 1.0, 2.0]
    gen = load_steps(
        SteppingSettings(t_end=3.0, dt=0.4, dt_max=0.4, grow=1.0), Program((0.0, 1.0), (1.0, 1.0)).breakpoints
    )
    steps = [next(gen)]
    try:
        while True:
            steps.append(gen.send(StepOutcome(True, "converged", 2)))
    except StopIteration:
        pass
    assert np.allclose([b for _, b in steps], [0.4 * k for k in range(1, 8)] + [3.0])  # no step ends on 1.0
