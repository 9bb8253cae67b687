"""The paper's specimens with analytic materials: biaxial quarter and a notched three-point-bending beam."""
import numpy as np
from scipy.optimize import brentq

from femdem_macro.fe import NewtonSettings, SteppingSettings, biaxial_quarter, run, three_point_bending
from femdem_macro.materials import LinearElasticSmallStrain, MaterialResponse, MaterialState, NeoHookeCompressible
from femdem_macro.materials.base import identity_F

from macro_helpers import LAMBDA, MU


class PrestressedNeoHooke:
    """Neo-Hooke plus an initial isotropic Cauchy stress −σ0 I carried as P = −σ0 J F^{-T}
    (a stand-in for the pre-compressed RVE: P ≠ 0 at F = I)."""

    def __init__(self, sigma0):
        self.nh, self.s0 = NeoHookeCompressible(LAMBDA, MU), sigma0

    def initial_state(self, n):
        return MaterialState(identity_F(n))

    def commit(self, s):
        return s

    def evaluate(self, F, state, *, tangent=True):
        P, A = self.nh.stress(F, tangent)
        J = np.linalg.det(F)
        Fi = np.linalg.inv(F)
        FiT = np.swapaxes(Fi, 1, 2)
        P = P - self.s0 * J[:, None, None] * FiT
        if tangent:  # d(J F^-T)_iJ/dF_kL = J (F^-1_Ji F^-1_Lk − F^-1_Li F^-1_Jk)
            A = A - self.s0 * J[:, None, None, None, None] * (
                np.einsum("nJi,nLk->niJkL", Fi, Fi) - np.einsum("nLi,nJk->niJkL", Fi, Fi))
        return MaterialResponse(P, A, MaterialState(F.copy()), {"converged": np.ones(F.shape[0], bool)})


def test_biaxial_quarter_smooth_is_homogeneous_and_matches_closed_form():
    s0 = 1e5
    pr = biaxial_quarter(PrestressedNeoHooke(s0), width=0.1, height=0.2, sigma0=s0, axial_strain=0.1,
                         newton=NewtonSettings(rtol=1e-12, atol=1e-8), stepping=SteppingSettings(dt=0.2))
    assert pr.mesh.n_elements == 4 and pr.mesh.cell_type == "quad8"
    res = run(pr)
    assert res.completed
    last = res.steps[-1]
    l2 = 0.9
    # lateral equilibrium: P11 = −σ0 (dead pressure on the reference left face), P11 = P_nh11 − σ0 l2
    l1 = brentq(lambda l1: MU * (l1 - 1 / l1) + LAMBDA * np.log(l1 * l2) / l1 - s0 * l2 + s0, 0.8, 1.5, xtol=1e-15)
    assert np.abs(last.gauss["F"] - np.diag([l1, l2])).max() < 1e-9
    assert abs(last.eps_axial + 0.1) < 1e-12
    assert abs(last.eps_vol - (l1 * l2 - 1)) < 1e-9
    # the top reaction equals the volume-averaged P22 times the quarter width
    assert abs(last.reactions["top"][1] / (last.P_avg[1, 1] * 0.05) - 1) < 1e-9
    assert res.steps[0].gauss["det_q_min"].shape == (16,)


def test_biaxial_quarter_frictional_top_is_heterogeneous():
    pr = biaxial_quarter(NeoHookeCompressible(LAMBDA, MU), 0.1, 0.2, 4, 4, top="frictional", axial_strain=0.1,
                         stepping=SteppingSettings(dt=0.25))
    res = run(pr)
    assert res.completed
    P22 = res.steps[-1].gauss["P"][:, 1, 1]
    assert np.ptp(P22) > 0.05 * np.abs(P22).max()  # friction at the platen perturbs the ends


def test_three_point_bending_small_strain_against_beam_theory():
    """Slender beam (L/d = 20), linear elastic: mid-span stiffness within 3% of Timoshenko theory
    (plane strain E' = E/(1−ν²)); the notched beam is more compliant."""
    E, nu = 30e9, 0.2
    lam, mu = E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))
    L, d = 2.0, 0.1
    pr = three_point_bending(LinearElasticSmallStrain(lam, mu), L, d, 80, 4, deflection=1e-4,
                             stepping=SteppingSettings(dt=1.0, dt_max=1.0))
    res = run(pr)
    F = -res.steps[-1].reactions["load"][1]
    Ep = E / (1 - nu**2)
    I = d**3 / 12
    G = mu
    k_theory = 1.0 / (L**3 / (48 * Ep * I) + L / (4 * (5 / 6) * G * d))
    assert abs(F / 1e-4 / k_theory - 1) < 0.03
    assert abs(res.steps[-1].reactions["support_left"][1] + res.steps[-1].reactions["support_right"][1] - F) < 1e-9 * F
    notched = run(three_point_bending(LinearElasticSmallStrain(lam, mu), L, d, 80, 4, notch=(0.05, 0.05),
                                      deflection=1e-4, stepping=SteppingSettings(dt=1.0, dt_max=1.0)))
    assert -notched.steps[-1].reactions["load"][1] < 0.8 * F
