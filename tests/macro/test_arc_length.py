"""Arc-length path following (fe/arc_length.py) through a snap-back: a bar of ten elements in
uniaxial strain, one of them 10 % weaker, of a softening damage material. Past the peak the weak element
softens and the others unload; the bar's end displacement must go back (snap-back), which
displacement control cannot follow. Checked against what every equilibrium of the bar has: a
uniform axial stress P_xx along it (1-D equilibrium), the weak element's strain growing
monotonically, and the other elements back on their elastic unloading line."""
import numpy as np

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, rectangle, roller, run
from femdem_macro.fe.arc_length import ArcLength, bordered_correction
from femdem_macro.fe.dogleg import SecantModel
from femdem_macro.fe.linsolve import BandLU
from femdem_macro.materials import DamageStVenantKirchhoff
from femdem_macro.materials.base import MaterialResponse

import scipy.sparse as sp

from macro_helpers import LAMBDA, MU

KAPPA0, KAPPA_F = 1e-3, 2e-3
N_EL = 10


class Weakened:
    """``inner`` with P and A scaled by ``factor`` (n_gp,) per Gauss point (a weaker element)."""

    def __init__(self, inner, factor):
        self.inner, self.factor = inner, np.asarray(factor, dtype=float)

    def initial_state(self, n):
        return self.inner.initial_state(n)

    def commit(self, trial):
        return self.inner.commit(trial)

    def evaluate(self, F, state, *, tangent=True):
        r = self.inner.evaluate(F, state, tangent=tangent)
        A = None if r.A is None else r.A * self.factor[:, None, None, None, None]
        return MaterialResponse(r.P * self.factor[:, None, None], A, r.state, r.diagnostics)


def bar(arc: bool):
    mesh = rectangle(float(N_EL), 1.0, N_EL, 1, "quad4")
    factor = np.ones(4 * N_EL)
    factor[4 * (N_EL // 2): 4 * (N_EL // 2) + 4] = 0.9  # the middle element
    mat = Weakened(DamageStVenantKirchhoff(LAMBDA, MU, kappa0=KAPPA0, kappa_f=KAPPA_F), factor)
    end = 1.2 * KAPPA0 * N_EL
    # rollers top and bottom: uniaxial strain, a 1-D problem (uniform F and P in each element)
    bcs = roller("left", 0) + roller("bottom", 1) + roller("top", 1) + [DisplacementBC("right", 0, end)]
    newton = NewtonSettings(rtol=1e-9, atol=1e-12, max_iter=25, arc_length=arc)
    return Problem(mesh, mat, bcs, newton=newton, stepping=SteppingSettings(dt=0.02, dt_max=0.02, dt_min=1e-6,
                                                                           max_steps=2000)), factor


def test_bordered_correction_solves_the_extended_system():
    rng = np.random.default_rng(5)
    n = 5
    K = np.eye(n) * 3 + 0.2 * rng.normal(size=(n, n))
    jt, R, w_f = rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)
    w_p_uhat, c = 0.7, -0.3
    du, dt = bordered_correction(SecantModel(sp.csr_matrix(K), BandLU(sp.csr_matrix(K))), jt, R, c, w_f, w_p_uhat)
    M = np.block([[K, jt[:, None]], [w_f[None, :], np.array([[w_p_uhat]])]])
    ref = np.linalg.solve(M, -np.append(R, c))
    assert np.allclose(np.append(du, dt), ref, atol=1e-12)


def test_arc_length_follows_the_snap_back_displacement_control_stops():
    prob, factor = bar(arc=False)
    stopped = run(prob)
    assert not stopped.completed  # displacement control: the step falls below dt_min at the snap-back

    prob, factor = bar(arc=True)
    res = run(prob)
    weak = factor < 1
    t = np.array([s.t for s in res.steps])
    assert res.completed and np.any(np.diff(t) < 0)  # the end displacement went back at least once
    eps_weak = [float(s.gauss["F"][weak, 0, 0].mean()) for s in res.steps]
    assert np.all(np.diff(eps_weak) > 0)  # the weak element only loads
    P_peak = max(float(s.gauss["P"][:, 0, 0].max()) for s in res.steps)
    for s in res.steps:
        P = s.gauss["P"][:, 0, 0]
        assert np.abs(P - P.mean()).max() <= 1e-6 * P_peak  # 1-D equilibrium: one axial stress
    P_mean = np.array([s.gauss["P"][:, 0, 0].mean() for s in res.steps])
    assert np.abs(np.diff(P_mean)).max() <= 0.05 * P_peak  # the branch followed in small steps, no jump
    last = res.steps[-1]
    assert P_mean[-1] < 0.2 * P_peak  # well into the softening branch
    # the others unloaded back below the damage threshold's strain (they never softened)
    assert np.all(last.gauss["F"][~weak, 0, 0] - 1 < 0.5 * KAPPA0)
