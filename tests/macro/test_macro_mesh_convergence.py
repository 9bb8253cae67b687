"""Mesh convergence: thick cylinder under internal pressure (plane strain) against Lamé."""
import numpy as np
import pytest

from femdem_macro.fe import (GaussGeometry, Pressure, Problem, SteppingSettings, gauss_square, gauss_triangle,
                             quarter_annulus, roller, run)
from femdem_macro.materials import LinearElasticSmallStrain, lame

E, NU, A_IN, B_OUT, P_IN = 2.0e9, 0.3, 1.0, 2.0, 1.0e6
LAM, MU = lame(E, NU)


def lame_ur(r):
    """Plane strain: u_r = (1+ν)/E [(1−2ν) C r + D / r], C = p a²/(b²−a²), D = p a² b²/(b²−a²)."""
    C = P_IN * A_IN**2 / (B_OUT**2 - A_IN**2)
    D = P_IN * A_IN**2 * B_OUT**2 / (B_OUT**2 - A_IN**2)
    return (1 + NU) / E * ((1 - 2 * NU) * C * r + D / r)


def l2_error(n, element, order):
    mesh = quarter_annulus(A_IN, B_OUT, n, n, element)
    bcs = roller("x_axis", 1) + roller("y_axis", 0)
    res = run(Problem(mesh, LinearElasticSmallStrain(LAM, MU), bcs, [Pressure("inner", P_IN)],
                      quadrature_order=order, stepping=SteppingSettings(dt=1.0, dt_max=1.0)))
    assert res.completed and res.steps[0].newton["iterations"] == 1
    g = GaussGeometry.build(mesh, gauss_triangle(6) if element.startswith("triangle") else gauss_square(4))
    uh = np.einsum("qa,eai->eqi", g.N, res.steps[0].u[mesh.cells])
    X = g.X
    r = np.hypot(X[..., 0], X[..., 1])
    u = lame_ur(r)[..., None] * X / r[..., None]
    return np.sqrt(np.sum(np.sum((uh - u) ** 2, -1) * g.dV) / np.sum(np.sum(u**2, -1) * g.dV))


@pytest.mark.parametrize("element,order,ns,expected", [
    ("quad4", 2, (2, 4, 8, 16), 2.0),
    ("quad8", 2, (2, 4, 8), 3.0),
    ("quad8", 3, (2, 4, 8), 3.0),
])
def test_lame_l2_rate(element, order, ns, expected):
    h = 1.0 / np.array(ns, dtype=float)
    err = np.array([l2_error(n, element, order) for n in ns])
    rate = np.polyfit(np.log(h), np.log(err), 1)[0]
    assert abs(rate - expected) < 0.25, (err, rate)
    assert err[-1] < (3e-3 if element == "quad4" else 5e-5)


@pytest.mark.parametrize("element,ns,order,bound", [
    ("triangle3", (4, 8, 16, 32), 2.0, 2e-3),
    ("triangle6", (2, 4, 8), 3.0, 1e-4),
])
def test_lame_l2_rate_triangles(element, ns, order, bound):
    """T3 (1 point) and T6 (3 points) on the quarter annulus split into triangles: at least the
    element's order (measured 1.85-1.99 for T3 past its coarse meshes, 3.2-3.5 for T6)."""
    h = 1.0 / np.array(ns, dtype=float)
    err = np.array([l2_error(n, element, None) for n in ns])
    rate = np.polyfit(np.log(h), np.log(err), 1)[0]
    assert rate > order - 0.15, (err, rate)
    assert err[-1] < bound, err
