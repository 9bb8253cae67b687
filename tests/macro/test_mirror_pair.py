"""The mirror-pair material (materials/mirror_pair.py) against analytic materials and a fake RVE backend."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from femdem_macro.materials import DamageStVenantKirchhoff, NeoHookeCompressible, StVenantKirchhoff
from femdem_macro.materials.base import MaterialResponse, MaterialState, identity_F
from femdem_macro.materials.mirror_pair import MIRROR, MirrorPair, mirror_F, mirror_tangent
from femdem_macro.materials.rve import RveMaterial
from femdem_protocol.messages import Result

from macro_helpers import LAMBDA, MU, fd_tangent

RNG = np.random.default_rng(11)
F_BATCH = np.eye(2) + 0.2 * RNG.uniform(-1, 1, (12, 2, 2))


class RotatedOrthotropicSVK:
    """St. Venant–Kirchhoff with an orthotropic stiffness whose axes are turned by ``angle`` [rad]:
    S_IJ = C_IJKL E_KL, P = F S, A_iJkL = δ_ik S_LJ + F_iM C_MJLQ F_kQ (C has the minor and major
    symmetries). Moduli in Pa. Not symmetric about x or y for angle ∉ {0, π/2}."""

    def __init__(self, c11=3.0e6, c22=1.0e6, c12=0.6e6, c66=0.5e6, angle=0.4):
        C0 = np.zeros((2, 2, 2, 2))
        C0[0, 0, 0, 0], C0[1, 1, 1, 1] = c11, c22
        C0[0, 0, 1, 1] = C0[1, 1, 0, 0] = c12
        for a, b in ((0, 1), (1, 0)):
            for c, d in ((0, 1), (1, 0)):
                C0[a, b, c, d] = c66
        c, s = np.cos(angle), np.sin(angle)
        R = np.array([[c, -s], [s, c]])
        self.C = np.einsum("Ia,Jb,Kc,Ld,abcd->IJKL", R, R, R, R, C0)

    def initial_state(self, n):
        return MaterialState(identity_F(n))

    def commit(self, trial):
        return trial

    def evaluate(self, F, state, *, tangent=True):
        E = 0.5 * (np.einsum("nkI,nkJ->nIJ", F, F) - np.eye(2))
        S = np.einsum("IJKL,nKL->nIJ", self.C, E)
        P = F @ S
        A = None
        if tangent:
            A = np.einsum("ik,nLJ->niJkL", np.eye(2), S) + np.einsum("niM,MJLQ,nkQ->niJkL", F, self.C, F)
        return MaterialResponse(P, A, MaterialState(F.copy()), {"converged": np.ones(len(F), bool)})




def test_mirror_of_the_mirror_is_identity():
    A = RNG.normal(size=(5, 2, 2, 2, 2))
    assert np.array_equal(mirror_F(mirror_F(F_BATCH)), F_BATCH)
    assert np.array_equal(mirror_tangent(mirror_tangent(A)), A)
    # M F M by matrix products, and the tangent's sign rule from the chain rule
    assert np.allclose(mirror_F(F_BATCH), MIRROR @ F_BATCH @ MIRROR, rtol=0, atol=0)
    assert np.allclose(mirror_tangent(A), np.einsum("ia,Jb,kc,Ld,nabcd->niJkL", MIRROR, MIRROR, MIRROR, MIRROR, A),
                       rtol=0, atol=0)


def test_anisotropic_test_material_tangent():
    """The test's own material: its tangent against finite differences (so the checks below can fail)."""
    m = RotatedOrthotropicSVK()
    st = m.initial_state(len(F_BATCH))
    A = m.evaluate(F_BATCH, st).A
    assert np.allclose(fd_tangent(m, F_BATCH, st), A, rtol=0, atol=1e-6 * np.abs(A).max())


@pytest.mark.parametrize("inner", [StVenantKirchhoff(LAMBDA, MU), NeoHookeCompressible(LAMBDA, MU)])
def test_pair_of_isotropic_material_is_the_material(inner):
    pair = MirrorPair(inner)
    r = pair.evaluate(F_BATCH, pair.initial_state(len(F_BATCH)))
    ref = inner.evaluate(F_BATCH, inner.initial_state(len(F_BATCH)))
    scale_P, scale_A = np.abs(ref.P).max(), np.abs(ref.A).max()
    assert np.abs(r.P - ref.P).max() <= 1e-12 * scale_P
    assert np.abs(r.A - ref.A).max() <= 1e-12 * scale_A
    assert r.state.n_points == len(F_BATCH) and np.array_equal(r.state.F, F_BATCH)


def test_pair_is_orthotropic():
    """Under a diagonal F the pair has P_xy = P_yx = 0 exactly (the inner material has not), its
    diagonal is the inner material's, and its response commutes with the reflection everywhere."""
    m = RotatedOrthotropicSVK()
    pair = MirrorPair(m)
    Fd = np.zeros((6, 2, 2))
    Fd[:, 0, 0], Fd[:, 1, 1] = 1 + 0.1 * RNG.uniform(-1, 1, 6), 1 + 0.1 * RNG.uniform(-1, 1, 6)
    r, a = pair.evaluate(Fd, pair.initial_state(6)), m.evaluate(Fd, m.initial_state(6))
    assert np.all(np.abs(a.P[:, 0, 1]) > 1e3)  # the inner material shears (Pa)
    assert np.all(r.P[:, 0, 1] == 0.0) and np.all(r.P[:, 1, 0] == 0.0)
    assert np.array_equal(r.P[:, [0, 1], [0, 1]], a.P[:, [0, 1], [0, 1]])
    # P_pair(M F M) = M P_pair(F) M, A likewise (symmetry about the x axis, hence about y too in 2D)
    n = len(F_BATCH)
    r1, r2 = pair.evaluate(F_BATCH, pair.initial_state(n)), pair.evaluate(mirror_F(F_BATCH), pair.initial_state(n))
    assert np.allclose(r2.P, mirror_F(r1.P), rtol=0, atol=1e-12 * np.abs(r1.P).max())
    assert np.allclose(r2.A, mirror_tangent(r1.A), rtol=0, atol=1e-12 * np.abs(r1.A).max())
    # and not trivially the inner material
    assert np.abs(r1.P - m.evaluate(F_BATCH, m.initial_state(n)).P).max() > 1e-3 * np.abs(r1.P).max()


def test_pair_tangent_is_derivative_of_pair_stress():
    """A_pair against a central difference of P_pair, h = 1e-6: error O(h² |∂³P|) ≪ 1e-6 of |A|."""
    pair = MirrorPair(RotatedOrthotropicSVK())
    st = pair.initial_state(len(F_BATCH))
    A = pair.evaluate(F_BATCH, st).A
    assert np.abs(fd_tangent(pair, F_BATCH, st) - A).max() <= 1e-6 * np.abs(A).max()


def test_pair_history_states_split_and_commit():
    """A history material: the pair's state carries both members' internal variables; the mirror
    copy's κ follows M F M (equal to the original's for this isotropic damage law)."""
    inner = DamageStVenantKirchhoff(LAMBDA, MU, kappa0=0.01, kappa_f=0.05)
    pair = MirrorPair(inner)
    st = pair.initial_state(3)
    assert set(st.fields) == {"kappa", "mirror_kappa"}
    F = np.eye(2) + np.array([[0.05, 0.03], [-0.02, 0.04]])
    F = np.repeat(F[None], 3, axis=0)
    r = pair.evaluate(F, st)
    committed = pair.commit(r.state)
    assert np.all(committed.fields["kappa"] > 0.01)
    assert np.allclose(committed.fields["mirror_kappa"], committed.fields["kappa"], rtol=1e-14)
    ref = inner.evaluate(F, inner.initial_state(3))
    assert np.allclose(r.P, ref.P, rtol=0, atol=1e-9 * np.abs(ref.P).max())
    with pytest.raises(ValueError, match="mirror_kappa"):
        pair.evaluate(F, inner.initial_state(3))


class FakeRveBackend:
    """An 'RVE' that is an analytic material: the snapshot of a key is its F; a job loads its
    snapshot_key's F, adds each ΔF of its stack and answers P (k, 2, 2). Records the DEM runs of
    every batch it is given."""

    def __init__(self, material):
        self.material, self.snap, self.batches, self.commits = material, {"init": np.eye(2)}, [], []

    def run(self, jobs):
        self.batches.append(sum(job.n_runs for job in jobs))
        out = []
        for job in jobs:
            F = self.snap[job.snapshot_key] + job.dF
            P = self.material.evaluate(F, self.material.initial_state(len(F)), tangent=False).P
            if job.trial_key is not None:
                self.snap[job.trial_key] = F[0]
            out.append(Result(id=job.id, P=P, trial_key=job.trial_key, info={"n_contacts": 10, "steps": 7},
                              runs=[{"n_contacts": 10, "steps": 7}] * (job.n_runs - 1)))
        return out

    def commit(self, step, keys):
        self.commits.append((step, dict(keys)))


def test_pair_around_rve_material_one_batch():
    """With an RveMaterial of 2n points (initial keys duplicated) all 2n·5 runs of an iteration are one
    batch; P equals the analytic pair's, the forward tangent its A within O(ε |∂²P|), over two steps."""
    m = RotatedOrthotropicSVK()
    n = 4
    backend = FakeRveBackend(m)
    pair = MirrorPair(RveMaterial(backend, ["init"] * (2 * n), tangent="forward", epsilon=1e-7))
    exact = MirrorPair(m)
    st = pair.initial_state(n)
    assert list(st.fields) == ["key", "mirror_key"]
    for F in (F_BATCH[:n], F_BATCH[:n] + 0.01 * RNG.uniform(-1, 1, (n, 2, 2))):
        r = pair.evaluate(F, st)
        ref = exact.evaluate(F, exact.initial_state(n))
        assert np.allclose(r.P, ref.P, rtol=0, atol=1e-9 * np.abs(ref.P).max())
        assert np.abs(r.A - ref.A).max() <= 1e-4 * np.abs(ref.A).max()
        assert backend.batches[-1] == 2 * n * 5
        assert np.array_equal(r.diagnostics["dem_steps"], np.full(n, 14))
        assert r.diagnostics["converged"].shape == (n,) and r.diagnostics["n_contacts"].shape == (n,)
        st = pair.commit(r.state)
    assert pair.counters["rve_jobs"] == 2 * 2 * n * 5  # the inner material's counters
    step, keys = backend.commits[-1]
    assert step == 2 and len(keys) == 2 * n and keys[n] == str(st.fields["mirror_key"][0])
    # the mirror copy's snapshot holds M F M
    assert np.array_equal(backend.snap[str(st.fields["mirror_key"][1])], mirror_F(F)[1])


# -- the scene field -------------------------------------------------------------------------------
ROOT = Path(__file__).resolve().parents[2]


def _demo(over):
    from femdem_studies.reproduce.biaxial import scene_variant

    base = {"material.n_grains": 40, "macro.mesh.nx": 1, "macro.mesh.ny": 1, "macro.displacements.2.uy": -0.0004,
            "solver.macro.initial_increment": 0.25, "solver.macro.max_increment": 0.25, "output.vtk": False,
            "output.figures": False}
    return scene_variant(ROOT / "scenes" / "demo-two-scale.toml", {**base, **over})


def test_scene_field_default_off_and_refused_for_analytic_material():
    from femdem_protocol.scene.loader import SceneError

    assert _demo({}).macro.material.mirror_pair is False
    assert _demo({"macro.material.model": "rve", "macro.material.mirror_pair": True}).macro.material.mirror_pair
    # a material table without `model` is the RVE's (the default), not a missing-discriminator error
    m = _demo({"macro.material.mirror_pair": True}).macro.material
    assert m.model == "rve" and m.mirror_pair
    with pytest.raises(SceneError, match=r"macro\.material\.mirror_pair: pairs DEM RVEs"):
        _demo({"macro.material.model": "saint-venant-kirchhoff", "macro.material.mirror_pair": True,
               "solver.macro.tangent": "exact"})


def test_two_scale_mirror_pair_run_resumes_bit_exact(tmp_path):
    """A two-scale run with mirror pairs (4 Gauss points, 8 RVEs of 40 discs, contact-network tangent:
    one RVE run per member and material call): recorded in the summary, twice the RVE runs per call,
    cancel + resume gives the same curve and Gauss-point fields bit for bit; resuming its checkpoint
    with the pairs off is refused."""
    import threading

    from femdem_macro.runner import execute
    from femdem_protocol.runs import RunCancelled

    scene = _demo({"macro.material.model": "rve", "macro.material.mirror_pair": True})
    full = tmp_path / "full"
    summary = execute(scene, full, workers=0)
    assert summary["completed"] and summary["mirror_pair"] is True
    res = json.loads((full / "results.json").read_text())
    # 2 members × 4 Gauss points per material call; the steps' calls plus one more (the run's first
    # evaluation: with the pairs off the same scene makes 4 × (calls + 1) runs)
    calls = sum(s["material_calls"] for s in res["steps"])
    assert summary["rve_jobs"] == 2 * 4 * (calls + 1)
    part, cancel = tmp_path / "part", threading.Event()

    def stop_at_2(ev):
        if ev["type"] == "step" and ev["step"] == 2:
            cancel.set()

    with pytest.raises(RunCancelled):
        execute(scene, part, on_event=stop_at_2, cancel=cancel, workers=0)
    ck = tmp_path / "ck"
    shutil.copytree(part, ck)
    assert execute(scene, part, workers=0, resume=True)["resumed_from_step"] == 2
    b = json.loads((part / "results.json").read_text())
    assert res["curve"] == b["curve"]
    assert [s["gauss"] for s in res["steps"]] == [s["gauss"] for s in b["steps"]]
    with pytest.raises(RuntimeError, match="mirror_pair"):
        execute(_demo({}), ck, workers=0, resume=True)
