"""Patch tests on distorted Q4 and Q8 meshes (exact to 1e-10)."""
import numpy as np
import pytest

from femdem_macro.fe import NewtonSettings, Problem, SteppingSettings, run
from femdem_macro.materials import LinearElasticSmallStrain, NeoHookeCompressible

from macro_helpers import LAMBDA, MU, affine_bcs, distorted_mesh

CASES = [("quad4", 2), ("quad8", 2), ("quad8", 3)]


@pytest.mark.parametrize("element,order", CASES)
def test_linear_field_reproduced_inside(element, order):
    mesh = distorted_mesh(element)
    H = np.array([[2e-3, -1e-3], [0.5e-3, -3e-3]])
    c = np.array([1e-3, -2e-3])
    bcs = affine_bcs("boundary", lambda t: t * H, c)
    pr = Problem(mesh, LinearElasticSmallStrain(LAMBDA, MU), bcs, quadrature_order=order,
                 stepping=SteppingSettings(dt=1.0, dt_max=1.0))
    res = run(pr)
    assert res.completed
    u_exact = mesh.points @ H.T + c
    err = np.abs(res.steps[-1].u - u_exact).max()
    assert err < 1e-10, err
    assert res.steps[-1].newton["iterations"] == 1  # linear problem: the predictor is exact
    eps = 0.5 * (H + H.T)
    sig = LAMBDA * np.trace(eps) * np.eye(2) + 2 * MU * eps
    assert np.abs(res.steps[-1].gauss["P"] - sig).max() < 1e-10 * MU


@pytest.mark.parametrize("element,order", CASES)
def test_homogeneous_F_gives_constant_stress(element, order):
    mesh = distorted_mesh(element)
    Fh = np.array([[1.25, 0.15], [-0.05, 0.85]])
    bcs = affine_bcs("boundary", lambda t: t * (Fh - np.eye(2)))
    pr = Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, quadrature_order=order,
                 newton=NewtonSettings(rtol=1e-13, atol=1e-9),
                 stepping=SteppingSettings(dt=0.25))
    res = run(pr)
    assert res.completed
    mat = NeoHookeCompressible(LAMBDA, MU)
    P_exact = mat.stress(Fh[None], False)[0][0]
    last = res.steps[-1]
    assert np.abs(last.gauss["F"] - Fh).max() < 1e-10
    assert np.abs(last.gauss["P"] - P_exact).max() < 1e-10 * np.abs(P_exact).max()
    u_exact = mesh.points @ (Fh - np.eye(2)).T
    assert np.abs(last.u - u_exact).max() < 1e-10
