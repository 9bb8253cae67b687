"""Known weak spot (a), fixed: a perturbed tangent run loads in its base run's sub-steps.

With sub-steps derived from max|ΔF| (``ceil(max|ΔF| / strain_per_step)``), ΔF0 = diag(1e-4,
-0.5e-4) = 5 sub-steps of 2e-5 exactly, and ΔF0 + ε e_x⊗e_x needs 6: the forward-difference
tangent then carries a jump / ε (measured: relative error 13 at ε = 1e-9, 0.13 at 1e-7, see
case 6).  ``run_increment(..., substeps_like=ΔF0)`` and ``femdem_rve.job.run_stack`` (the perturbed
runs ``dF[1:]`` of a job load in ``dF[0]``'s sub-steps; a one-run job split off by the service
carries ``Job.substeps_like``) remove it.
"""
import numpy as np

from femdem_studies.hard.common import base_params, tiny_packing
from femdem_studies.hard.eps_sweep import DF0, tangent_fd
from femdem_studies.hard.macro_rve import rve_material
from femdem_rve.job import run_increment

E00 = np.array([[1.0, 0.0], [0.0, 0.0]])


def test_substeps_like_gives_the_perturbed_run_the_base_substeps():
    p = base_params(tol_unbalanced=1e-4, tol_stress=1e-6)
    st = tiny_packing(40, p)
    base = run_increment(st, DF0, p)[1]
    plain = run_increment(st, DF0 + 1e-7 * E00, p)[1]
    like = run_increment(st, DF0 + 1e-7 * E00, p, substeps_like=DF0)[1]
    assert base.load_steps == 5 and plain.load_steps == 6 and like.load_steps == 5
    # with the same sub-steps the perturbed stress differs from the base one by O(eps |A|), |A| ~ 1.4e7 Pa
    assert np.abs(like.P - base.P).max() < 1e-7 * 5e7
    # the extra sub-step alone moves P by a jump that, divided by eps, is > 0.5 % of |A|
    # (measured 0.7 % with the network time step, 1-2 % with the former min sqrt(m/kn))
    assert np.abs(plain.P - like.P).max() / 1e-7 > 0.005 * 1.4e7


def test_rve_material_forward_tangent_at_a_tiny_eps_matches_the_smooth_limit():
    p = base_params(tol_unbalanced=1e-4, tol_stress=1e-6)
    st = tiny_packing(40, p)
    ref = tangent_fd(st, base_params(tol_unbalanced=1e-4, tol_stress=1e-6, substeps=5), 3e-7, "central", "relax")
    with rve_material(st, p, 1) as mat:
        mat.epsilon = 1e-7
        replies = []
        run = mat.backend.run
        mat.backend.run = lambda jobs: replies.extend(run(jobs)) or replies[-len(jobs):]
        resp = mat.evaluate((np.eye(2) + DF0)[None], mat.initial_state(1))
    assert {d["load_steps"] for r in replies for d in (r.info, *r.runs)} == {5}
    assert [r.P.shape for r in replies] == [(5, 2, 2)]  # one job: the base and 4 perturbed runs
    err = np.linalg.norm(resp.A[0] - ref) / np.linalg.norm(ref)
    assert err < 1e-4, err  # without substeps_like: ~0.13 (case 6)
