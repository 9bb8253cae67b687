"""Homogeneous finite-strain tests against closed forms (plane strain, neo-Hooke) and rigid rotation."""
import numpy as np
import pytest
from scipy.optimize import brentq

from femdem_macro.fe import DisplacementBC, NewtonSettings, Problem, SteppingSettings, rectangle, roller, run
from femdem_macro.materials import NeoHookeCompressible, StVenantKirchhoff

from macro_helpers import LAMBDA, MU, affine_bcs

TIGHT = NewtonSettings(rtol=1e-13, atol=1e-10)


def nh_P(l1, l2):
    J = l1 * l2
    return np.array([MU * (l1 - 1 / l1) + LAMBDA * np.log(J) / l1, MU * (l2 - 1 / l2) + LAMBDA * np.log(J) / l2])


@pytest.mark.parametrize("l1", [1.4, 0.7])
@pytest.mark.parametrize("element", ["quad4", "quad8"])
def test_uniaxial_plane_strain(element, l1):
    Lx, Ly = 2.0, 1.0
    mesh = rectangle(Lx, Ly, 3, 2, element)
    bcs = roller("left", 0) + roller("bottom", 1) + [DisplacementBC("right", 0, (l1 - 1) * Lx)]
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, newton=TIGHT, stepping=SteppingSettings(dt=0.2)))
    assert res.completed
    # closed form: P22 = 0  <=>  mu (l2^2 - 1) + lambda ln(l1 l2) = 0
    l2 = brentq(lambda l2: MU * (l2**2 - 1) + LAMBDA * np.log(l1 * l2), 0.2, 3.0, xtol=1e-15)
    P11 = nh_P(l1, l2)[0]
    last = res.steps[-1]
    assert abs(last.gauss["F"][:, 1, 1] - l2).max() < 1e-8
    assert abs(last.gauss["P"][:, 0, 0] / P11 - 1).max() < 1e-8
    assert abs(last.gauss["P"][:, 1, 1]).max() < 1e-8 * abs(P11)
    # reaction on the right face = P11 * Ly (thickness 1); left face opposite
    assert abs(last.reactions["right"][0] / (P11 * Ly) - 1) < 1e-8
    assert abs(last.reactions["left"][0] + last.reactions["right"][0]) < 1e-8 * abs(P11)
    # Cauchy: sigma11 = P11 * l1 / J
    assert abs(last.sigma_avg[0, 0] / (P11 / l2) - 1) < 1e-8
    assert abs(last.eps_vol - (l1 * l2 - 1)) < 1e-10


@pytest.mark.parametrize("element", ["quad4", "quad8"])
def test_biaxial_plane_strain(element):
    l1, l2 = 1.3, 0.8
    mesh = rectangle(1.0, 1.5, 2, 3, element)
    bcs = roller("left", 0) + roller("bottom", 1) + [
        DisplacementBC("right", 0, l1 - 1.0), DisplacementBC("top", 1, (l2 - 1.0) * 1.5)]
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, newton=TIGHT, axial_direction=1,
                      stepping=SteppingSettings(dt=0.25)))
    assert res.completed
    P = nh_P(l1, l2)
    last = res.steps[-1]
    assert np.abs(last.gauss["P"][:, 0, 0] / P[0] - 1).max() < 1e-8
    assert np.abs(last.gauss["P"][:, 1, 1] / P[1] - 1).max() < 1e-8
    assert np.abs(last.P_avg - np.diag(P)).max() < 1e-8 * np.abs(P).max()
    assert abs(last.eps_axial - (l2 - 1)) < 1e-12


def rotation(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


@pytest.mark.parametrize("Material", [NeoHookeCompressible, StVenantKirchhoff])
@pytest.mark.parametrize("element", ["quad4", "quad8"])
def test_rigid_rotation_90_degrees_gives_zero_stress(Material, element):
    mesh = rectangle(1.0, 1.0, 2, 2, element)
    mesh.add_set("boundary", lambda X: (X[:, 0] < 1e-9) | (X[:, 0] > 1 - 1e-9) | (X[:, 1] < 1e-9) | (X[:, 1] > 1 - 1e-9))
    bcs = affine_bcs("boundary", lambda t: rotation(0.5 * np.pi * t) - np.eye(2))
    res = run(Problem(mesh, Material(LAMBDA, MU), bcs, newton=NewtonSettings(rtol=1e-12, atol=1e-6),
                      stepping=SteppingSettings(dt=0.1, dt_max=0.1)))
    assert res.completed and len(res.steps) == 10
    last = res.steps[-1]
    assert np.abs(last.gauss["F"] - rotation(0.5 * np.pi)).max() < 1e-12
    assert np.abs(last.gauss["P"]).max() < 1e-9 * MU
    assert np.abs(last.sigma_avg).max() < 1e-9 * MU


def test_stretch_then_rotation_rotates_stress():
    """F = R(90°) U: P = R P(U), sigma = R sigma(U) R^T (objectivity)."""
    U = np.array([[1.2, 0.05], [0.05, 0.9]])
    mesh = rectangle(1.0, 1.0, 2, 2, "quad8")
    mesh.add_set("boundary", lambda X: (X[:, 0] < 1e-9) | (X[:, 0] > 1 - 1e-9) | (X[:, 1] < 1e-9) | (X[:, 1] > 1 - 1e-9))
    H = lambda t: rotation(0.5 * np.pi * t) @ (np.eye(2) + t * (U - np.eye(2))) - np.eye(2)  # noqa: E731
    mat = NeoHookeCompressible(LAMBDA, MU)
    res = run(Problem(mesh, mat, affine_bcs("boundary", H), newton=NewtonSettings(rtol=1e-12, atol=1e-6),
                      stepping=SteppingSettings(dt=0.1, dt_max=0.1)))
    assert res.completed
    R = rotation(0.5 * np.pi)
    PU = mat.stress(U[None], False)[0][0]
    last = res.steps[-1]
    assert np.abs(last.gauss["P"] - R @ PU).max() < 1e-9 * np.abs(PU).max()
    sU = PU @ U.T / np.linalg.det(U)
    assert np.abs(last.sigma_avg - R @ sU @ R.T).max() < 1e-9 * np.abs(sU).max()
