"""Shared histories stay on one deformation through softening (fe/group_constraint.py): the
gradient operator against the FE kinematics, the penalty inactive without sharing, and a homogeneous
softening test (analytic damage material, closed-form answer) on the fundamental path."""
import numpy as np
import pytest

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, rectangle, roller, run
from femdem_macro.fe.group_constraint import GroupConstraint, gradient_operator
from femdem_macro.fe.system import DiscreteSystem
from femdem_macro.materials import DamageStVenantKirchhoff
from femdem_macro.materials.shared_history import SharedHistory

from macro_helpers import LAMBDA, MU, distorted_mesh

KAPPA0, KAPPA_F = 1e-3, 5e-3


def test_gradient_operator_is_the_fe_kinematics():
    """F(u) − I = B u for random displacements on a distorted Q8 mesh (F is affine in u)."""
    mesh = distorted_mesh("quad8", n=2)
    system = DiscreteSystem(mesh, [])
    B = gradient_operator(system)
    u = np.random.default_rng(3).normal(scale=1e-2, size=system.assembler.n_dof)
    F = system.F(u)
    assert np.abs((B @ u).reshape(F.shape) - (F - np.eye(2))).max() <= 1e-13


def test_no_sharing_no_rows():
    system = DiscreteSystem(rectangle(1.0, 1.0, 2, 2, "quad8"), roller("left", 0) + roller("bottom", 1))
    n_gp = system.F(np.zeros(system.assembler.n_dof)).shape[0]
    c = GroupConstraint(system, gradient_operator(system), np.arange(n_gp))
    assert not c.active and c.spread(np.ones(system.assembler.n_dof)) == 0.0


def closed_form(eps_yy):
    """Homogeneous uniaxial stress (P_xx = 0) of the damage material at F_yy = 1 + eps_yy:
    S⁰_xx = 0 gives E_xx = −λ E_yy / (λ + 2μ); P_yy = (1 − d(η)) F_yy S⁰_yy."""
    Eyy = 0.5 * ((1 + eps_yy) ** 2 - 1)
    Exx = -LAMBDA * Eyy / (LAMBDA + 2 * MU)
    eta = np.hypot(Exx, Eyy)
    k = np.maximum(eta, KAPPA0)
    d = np.where(eta > KAPPA0, 1 - KAPPA0 / k * np.exp(-(k - KAPPA0) / KAPPA_F), 0.0)
    S0yy = LAMBDA * (Exx + Eyy) + 2 * MU * Eyy
    return np.sqrt(1 + 2 * Exx), (1 - d) * (1 + eps_yy) * S0yy


@pytest.mark.parametrize("use_dogleg", [False, True])
def test_homogeneous_softening_stays_on_the_fundamental_path(use_dogleg):
    """Uniaxial tension of a 2 x 2 Q8 square to 20 x the peak strain (damage d ≈ 0.98): every
    Gauss point shares one history at every step (their F within 1e-12), and F_xx, P_yy follow the
    closed form to 1e-8 of the peak stress, through the peak and the softening branch (Newton, and
    the dogleg trust region)."""
    mesh = rectangle(1.0, 1.0, 2, 2, "quad8")
    top = 20 * KAPPA0
    bcs = roller("left", 0) + roller("bottom", 1) + [DisplacementBC("top", 1, top)]
    mat = SharedHistory(DamageStVenantKirchhoff(LAMBDA, MU, kappa0=KAPPA0, kappa_f=KAPPA_F))
    res = run(Problem(mesh, mat, bcs, newton=NewtonSettings(rtol=1e-12, atol=1e-12, dogleg=use_dogleg), axial_direction=1,
                      stepping=SteppingSettings(dt=0.025)))
    assert res.completed
    _, P_peak = closed_form(np.linspace(0, top, 2001))
    P_peak = float(np.max(P_peak))
    softened = 0
    for s in res.steps:
        F, P = s.gauss["F"], s.gauss["P"]
        assert np.abs(F - F[0]).max() <= 1e-12
        Fxx, Pyy = closed_form(F[0, 1, 1] - 1)
        assert abs(F[0, 0, 0] - Fxx) <= 1e-10
        assert np.abs(P[:, 1, 1] - Pyy).max() <= 1e-8 * P_peak
        softened += Pyy < 0.5 * P_peak and F[0, 1, 1] - 1 > 2 * KAPPA0
    assert softened >= 3  # the run goes well into the softening branch


def _homogeneous_quarter():
    """2 x 2 Q8 square, symmetry rollers left and bottom, top prescribed; all 16 Gauss points one
    group; a homogeneous trial (F = diag(1 + a, 1 + b)) and its committed state (F = I)."""
    mesh = rectangle(1.0, 1.0, 2, 2, "quad8")
    system = DiscreteSystem(mesh, roller("left", 0) + roller("bottom", 1) + [DisplacementBC("top", 1, 1.0)])
    n_gp = system.F(np.zeros(system.assembler.n_dof)).shape[0]
    c = GroupConstraint(system, gradient_operator(system), np.zeros(n_gp, dtype=np.int64))
    X = mesh.points
    def field(a, b):
        return np.column_stack([a * X[:, 0], b * X[:, 1]]).ravel()
    return system, c, field, n_gp


def test_trust_region_shortens_towards_the_consistent_move():
    """A homogeneous predictor (lateral a = 0.04, prescribed b = −0.002) cut by the trust region
    max_dF = 0.02: halving the free part alone parts the group (interior nodes stop following the
    platen); shortened towards the consistent move it stays on one F, within the region."""
    from femdem_macro.fe.newton import StepOutcome, _trust

    system, c, field, n_gp = _homogeneous_quarter()
    f, p = system.partition.free, system.partition.prescribed
    full = field(0.04, -0.002)
    u = np.zeros(system.assembler.n_dof)
    u[p] = full[p]  # the step's prescribed part, the free dofs still committed
    du = full[f]
    Fc = np.repeat(np.eye(2)[None], n_gp, axis=0)
    for constraint, parted in ((None, True), (c, False)):
        d, msg = _trust(system, u, du.copy(), Fc, 0.02, StepOutcome(False, "", 0), constraint)
        assert msg is None
        v = u.copy()
        v[f] += d
        F = system.F(v)
        assert np.abs(F - Fc).max() <= 0.02
        assert (c.spread(v) > 1e-4) == parted, c.spread(v)


def test_penalty_pulls_a_parted_group_back():
    """u parted by 1e-6 in a non-homogeneous mode: one solve with K_ff + s GᵀG (K of an isotropic
    elastic tangent) and the pull-back force brings the spread down by a factor 1000 or more."""
    system, c, field, n_gp = _homogeneous_quarter()
    f = system.partition.free
    from femdem_macro.materials import StVenantKirchhoff

    A = StVenantKirchhoff(LAMBDA, MU).evaluate(system.F(np.zeros(system.assembler.n_dof)),
                                              StVenantKirchhoff(LAMBDA, MU).initial_state(n_gp)).A
    data = system.stiffness_data(A.reshape(-1, 2, 2, 2, 2), 0.0)
    Kff, _ = system.blocks(data)
    lu, _ = system.factorize(data, extra_ff=c.matrix_ff(Kff))
    u = field(0.01, 0.0)
    u[f] += 1e-6 * np.sin(np.arange(f.size))
    before = c.spread(u)
    u[f] += lu.solve(-c.force(u))
    assert before > 1e-7 and c.spread(u) <= 1e-3 * before
