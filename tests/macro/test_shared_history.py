"""Gauss points of one history share one evaluation (materials/shared_history.py): against the
unshared material (analytic, history-dependent), an RVE material on a fake backend, and a two-scale
run of the demo scene."""
import json
from pathlib import Path

import numpy as np
import pytest

from femdem_macro.materials import DamageStVenantKirchhoff
from femdem_macro.materials.base import MaterialState
from femdem_macro.materials.rve import RveMaterial
from femdem_macro.materials.shared_history import SharedHistory, history_groups

from macro_helpers import LAMBDA, MU
from test_macro_newton import CallCounter
from test_mirror_pair import FakeRveBackend, RotatedOrthotropicSVK

F0 = np.eye(2) + np.array([[-0.004, 0.0], [0.0, 0.002]])
F1 = np.eye(2) + np.array([[0.003, 0.001], [0.0, -0.005]])


def damage():
    return DamageStVenantKirchhoff(LAMBDA, MU, kappa0=1e-3, kappa_f=5e-3)


def test_groups_need_equal_internal_variables_and_close_committed_and_trial_F():
    st = MaterialState(np.repeat(np.eye(2)[None], 6, axis=0),
                       {"key": np.array(["a", "a", "a", "b", "a", "a"], dtype=object),
                        "kappa": np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.0])})
    F = np.repeat(F0[None], 6, axis=0)
    F[1, 0, 0] += 1e-13   # within 1e-12: shares with 0
    F[2, 1, 1] += 1e-11   # beyond: its own
    # point 3 has another key; point 4's committed F differs by 1e-8; point 5's kappa is -0.0
    # (a mirror image's zero), which is the same internal variable as 0.0
    st.F[4, 0, 1] = 1e-8
    assert history_groups(F, st, 1e-12).tolist() == [0, 0, 2, 3, 4, 0]
    assert history_groups(F, st, 1e-10).tolist() == [0, 0, 0, 3, 4, 0]
    assert history_groups(F, st, 1e-7).tolist() == [0, 0, 0, 3, 0, 0]
    assert history_groups(F, st, 0.0).tolist() == [0, 1, 2, 3, 4, 0]


def test_shared_points_get_the_representatives_answer_others_their_own():
    """6 points: 0-2 one history (F within 1e-14), 3-5 distinct. One inner call of 4 points; the
    distinct points' P and tangent bitwise those of the unshared material, the group's its first
    point's; diagnostics per point; over a committed step the group keeps sharing, and a member
    that departs by 1e-6 is evaluated from the shared committed state (its exact history)."""
    inner = CallCounter(damage())
    mat = SharedHistory(inner)
    ref = damage()
    F = np.array([F0, F0 + 1e-14, F0 - 1e-14, F1, 1.5 * F1 - 0.5 * np.eye(2), F0 + 1e-7])
    st = mat.initial_state(6)
    r = mat.evaluate(F, st)
    u = ref.evaluate(F, ref.initial_state(6))
    assert [n for n, _ in inner.calls] == [4] and r.diagnostics["shared_groups"] == 4
    assert np.array_equal(r.P[3:], u.P[3:]) and np.array_equal(r.A[3:], u.A[3:])
    assert np.array_equal(r.P[1], r.P[0]) and np.array_equal(r.P[2], r.P[0]) and np.array_equal(r.P[0], u.P[0])
    assert np.abs(r.P[:3] - u.P[:3]).max() <= 1e-10 * np.abs(u.P).max()  # the sharing error: O(tol)
    assert np.array_equal(r.state.F[1], F[0]) and np.array_equal(r.state.fields["kappa"][:3], u.state.fields["kappa"][[0, 0, 0]])
    assert r.diagnostics["converged"].shape == (6,)
    st = mat.commit(r.state)
    # step 2: points 0 and 1 stay together, point 2 departs by 1e-6
    F2 = np.array([F1, F1 + 1e-14, F1 + 1e-6, F1, F1, F1])
    r2 = mat.evaluate(F2, st)
    assert inner.calls[-1][0] == 5 and r2.diagnostics["shared_groups"] == 5   # {0, 1}, 2, 3, 4, 5
    alone = ref.evaluate(F2[2:3], st.take(np.array([2])))
    assert np.array_equal(r2.P[2], alone.P[0])
    assert not np.array_equal(r2.P[2], r2.P[0])


def test_unshared_batch_is_passed_through_unchanged():
    inner = CallCounter(damage())
    mat = SharedHistory(inner)
    F = np.array([F0, F1, F0 + 1e-6])
    r = mat.evaluate(F, mat.initial_state(3))
    u = damage().evaluate(F, damage().initial_state(3))
    assert [n for n, _ in inner.calls] == [3] and np.array_equal(r.P, u.P) and np.array_equal(r.A, u.A)


def test_around_an_rve_material_fewer_runs_and_one_committed_key_per_group():
    backend = FakeRveBackend(RotatedOrthotropicSVK())
    mat = SharedHistory(RveMaterial(backend, ["init"] * 4, tangent="forward", epsilon=1e-7))
    st = mat.initial_state(4)
    F = np.array([F0, F0 + 1e-15, F1, F0])
    r = mat.evaluate(F, st)
    assert backend.batches == [2 * 5]  # two groups, a base and 4 perturbed runs each
    keys = r.state.fields["key"]
    assert keys[0] == keys[1] == keys[3] != keys[2]
    mat.commit(r.state)
    step, committed = backend.commits[-1]
    assert step == 1 and committed[0] == committed[1] == committed[3] == str(keys[0])
    assert mat.counters["rve_jobs"] == 10


def test_inside_a_mirror_pair_a_point_and_its_mirror_copy_share_while_F_is_diagonal():
    """With F_xy = 1e-17 (FE round-off), the pair's members (F and M F M) are one history: one
    evaluation for all points and members, and the pair's shear components exactly 0; unshared,
    they are not (the two members see different F)."""
    from femdem_macro.materials.mirror_pair import MirrorPair

    n = 3
    F = np.repeat(F0[None], n, axis=0)
    F[:, 0, 1] = 1e-17
    F[1, 1, 1] += 1e-16
    backend = FakeRveBackend(RotatedOrthotropicSVK())
    shared = MirrorPair(SharedHistory(RveMaterial(backend, ["init"] * (2 * n), tangent="forward", epsilon=1e-7)))
    r = shared.evaluate(F, shared.initial_state(n))
    assert backend.batches == [5]  # one group of 2n inner points: 1 base + 4 perturbed runs
    assert np.all(r.P[:, 0, 1] == 0.0) and np.all(r.P[:, 1, 0] == 0.0)
    odd = [(0, 0, 0, 1), (0, 0, 1, 0), (0, 1, 0, 0), (1, 0, 0, 0), (1, 1, 0, 1), (1, 1, 1, 0), (0, 1, 1, 1), (1, 0, 1, 1)]
    assert all(np.all(r.A[(slice(None), *ix)] == 0.0) for ix in odd)
    plain = MirrorPair(RveMaterial(FakeRveBackend(RotatedOrthotropicSVK()), ["init"] * (2 * n), tangent="forward",
                                   epsilon=1e-7))
    rp = plain.evaluate(F, plain.initial_state(n))
    assert np.any(rp.P[:, 0, 1] != 0.0)
    assert np.abs(rp.P - r.P).max() <= 1e-9 * np.abs(r.P).max()


def test_tolerance_is_validated():
    with pytest.raises(ValueError, match="tol"):
        SharedHistory(damage(), tol=-1.0)


# -- the scene field and a two-scale run -----------------------------------------------------------
ROOT = Path(__file__).resolve().parents[2]


def _demo(over):
    from femdem_studies.reproduce.biaxial import scene_variant

    base = {"material.n_grains": 40, "macro.mesh.nx": 1, "macro.mesh.ny": 1, "macro.displacements.2.uy": -0.0004,
            "solver.macro.initial_increment": 0.25, "solver.macro.max_increment": 0.25, "output.vtk": False,
            "output.figures": False, "solver.macro.tangent": "contact-network"}
    return scene_variant(ROOT / "scenes" / "demo-two-scale.toml", {**base, **over})


def test_two_scale_run_of_a_homogeneous_scene_evaluates_one_rve_per_call(tmp_path):
    """The demo scene on one Q8 element with mirror-pair RVEs (orthotropic, so the quarter's
    symmetry conditions admit the homogeneous solution): with share_histories its 4 Gauss points
    and their mirror copies (F diagonal: M F M = F) are one group in every call (an eighth of the
    RVE runs), their F agree to round-off to the end, and the curve is that of the unshared run to
    within the RVE's noise (1 % of the largest q)."""
    from femdem_macro.runner import execute

    assert _demo({}).macro.material.share_histories is False
    pair = {"macro.material.model": "rve", "macro.material.mirror_pair": True}
    shared = execute(_demo({**pair, "macro.material.share_histories": True}), tmp_path / "shared", workers=0)
    plain = execute(_demo(pair), tmp_path / "plain", workers=0)
    assert shared["completed"] and shared["share_histories"] is True and plain["share_histories"] is False
    res = json.loads((tmp_path / "shared" / "results.json").read_text())
    ref = json.loads((tmp_path / "plain" / "results.json").read_text())
    calls = sum(s["material_calls"] for s in res["steps"])
    assert shared["rve_jobs"] == calls + 1  # one RVE run per call (the run's first evaluation too)
    assert plain["rve_jobs"] == 2 * 4 * (sum(s["material_calls"] for s in ref["steps"]) + 1)
    for s in res["steps"]:
        F = np.asarray(s["gauss"]["F"])
        assert np.ptp(F, axis=0).max() <= 1e-12, s["step"]
    # without sharing the RVEs amplify the round-off (measured: spread 8e-8 at the first step, 5e-7 at the last)
    assert max(np.ptp(np.asarray(s["gauss"]["F"]), axis=0).max() for s in ref["steps"]) > 1e-10
    q, q0 = np.asarray(res["curve"]["deviatoric_stress"]), np.asarray(ref["curve"]["deviatoric_stress"])
    assert q.shape == q0.shape and np.abs(q - q0).max() <= 0.01 * np.abs(q0).max()
