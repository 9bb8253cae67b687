"""Contract test: the RVE material (materials/rve.py, written against the Material interface) runs in
the macro driver. A fake backend stands in for the DEM service: snapshots are committed F's and
P is neo-Hooke, so the two-scale answer must equal the single-scale one."""
import numpy as np
import pytest

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, fixed, rectangle, run
from femdem_macro.materials import NeoHookeCompressible
from femdem_protocol.messages import Result

from macro_helpers import LAMBDA, MU

rve = pytest.importorskip("femdem_macro.materials.rve")


class FakeBackend:
    def __init__(self, n):
        self.store = {f"init:{g}": np.eye(2) for g in range(n)}
        self.nh = NeoHookeCompressible(LAMBDA, MU)
        self.batches, self.commits = [], []

    def run(self, jobs):
        """One Result per job: P of every run of its ΔF stack (k, 2, 2), the base run's A if asked."""
        self.batches.append(sum(job.n_runs for job in jobs))  # DEM runs of the batch
        out = []
        for job in jobs:
            F = self.store[job.snapshot_key] + job.dF
            P, A = self.nh.stress(F, True)
            if job.trial_key is not None:
                self.store[job.trial_key] = F[0]
            out.append(Result(id=job.id, P=P, tangent=A[0] if job.tangent else None, trial_key=job.trial_key,
                              info={"steps": 1, "time_s": 0.0},
                              runs=[{"steps": 1, "time_s": 0.0}] * (job.n_runs - 1)))
        return out

    def commit(self, step, keys):
        self.commits.append((step, dict(keys)))


@pytest.mark.parametrize("tangent", ["forward", "contact-network"])
def test_rve_material_in_the_driver(tangent):
    mesh = rectangle(1.0, 1.0, 2, 2, "quad8")
    bcs = fixed("bottom") + [DisplacementBC("top", 0, 0.05), DisplacementBC("top", 1, -0.1)]
    n_gp = 16
    backend = FakeBackend(n_gp)
    mat = rve.RveMaterial(backend, [f"init:{g}" for g in range(n_gp)], tangent=tangent)
    newton = NewtonSettings(rtol=1e-10, atol=1e-6, max_iter=40)
    steps = SteppingSettings(dt=0.25, dt_max=0.25, grow=1.0)
    res = run(Problem(mesh, mat, bcs, newton=newton, stepping=steps))
    ref = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, newton=newton, stepping=steps))
    assert res.completed
    assert np.abs(res.steps[-1].u - ref.steps[-1].u).max() < 1e-8
    assert len(backend.commits) == len(res.steps) == 4
    per_point = 5 if tangent == "forward" else 1
    iters = sum(s.newton["iterations"] for s in res.steps)
    assert backend.batches == [per_point * n_gp] * (1 + iters)  # one batch per evaluation
    assert res.steps[0].newton["material_diagnostics"]["rve_jobs"] == per_point * n_gp * res.steps[0].newton["iterations"]
