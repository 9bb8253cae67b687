"""T3 and T6 triangles: quadrature exactness, shape functions, patch tests on distorted meshes (exact to
1e-10), mesh orientation and the lumped mass."""
from math import factorial

import numpy as np
import pytest

from femdem_macro.fe import (
    ElementTriangle3,
    ElementTriangle6,
    Mesh,
    NewtonSettings,
    Problem,
    SteppingSettings,
    gauss_triangle,
    rectangle,
    run,
    split_quads,
    triangle3_to_triangle6,
)
from femdem_macro.fe.dynamics import lumped_mass
from femdem_macro.fe.kinematics import GaussGeometry
from femdem_macro.materials import LinearElasticSmallStrain, NeoHookeCompressible

from macro_helpers import LAMBDA, MU, affine_bcs

DEGREE = {1: 1, 3: 2, 6: 4}


def monomial_integral(i: int, j: int) -> float:
    """∫ ξ^i η^j over the reference triangle = i! j! / (i + j + 2)!."""
    return factorial(i) * factorial(j) / factorial(i + j + 2)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_triangle_rule_exact_to_its_degree_and_not_beyond(n):
    q = gauss_triangle(n)
    s, t = q.points[:, 0], q.points[:, 1]
    d = DEGREE[n]
    for i in range(d + 1):
        for j in range(d + 1 - i):
            assert abs(np.sum(q.weights * s**i * t**j) - monomial_integral(i, j)) < 1e-15, (i, j)
    worst = max(abs(np.sum(q.weights * s**i * t ** (d + 1 - i)) - monomial_integral(i, d + 1 - i))
                for i in range(d + 2))
    assert worst > 1e-5  # one degree more is not integrated exactly: the check can fail


@pytest.mark.parametrize("element", [ElementTriangle3(), ElementTriangle6()], ids=["T3", "T6"])
def test_shape_functions_interpolate_and_their_gradients_match_finite_differences(element):
    N = element.shape(element.nodes)
    assert np.abs(N - np.eye(element.n_nodes)).max() < 1e-15  # N_a(x_b) = δ_ab
    xi = np.random.default_rng(3).uniform(0.05, 0.45, (7, 2))
    assert np.abs(element.shape(xi).sum(axis=1) - 1).max() < 1e-14  # partition of unity
    assert np.abs(element.gradient(xi).sum(axis=1)).max() < 1e-13
    h = 1e-6
    for J in range(2):
        e = np.zeros(2)
        e[J] = h
        fd = (element.shape(xi + e) - element.shape(xi - e)) / (2 * h)
        assert np.abs(element.gradient(xi)[:, :, J] - fd).max() < 1e-9
    # edges: end, end, (middle) in ccw order, as the edge elements expect
    x = element.nodes
    for edge in element.edges:
        a, b = x[edge[0]], x[edge[1]]
        if edge.size == 3:
            assert np.allclose(x[edge[2]], 0.5 * (a + b))


def distorted_triangles(element: str, n: int = 3, amplitude: float = 0.12, seed: int = 1) -> Mesh:
    """Unit square, n×n cells split into 2n² triangles, every interior node moved randomly (T6: the
    midside nodes too, so the edges are curved)."""
    q4 = rectangle(1.0, 1.0, n, n, "quad4")
    pts, cells = q4.points.copy(), split_quads(q4.cells)
    if element == "triangle6":
        pts, cells = triangle3_to_triangle6(pts, cells)
    inner = np.flatnonzero((pts[:, 0] > 1e-9) & (pts[:, 0] < 1 - 1e-9) & (pts[:, 1] > 1e-9) & (pts[:, 1] < 1 - 1e-9))
    rng = np.random.default_rng(seed)
    pts[inner] += amplitude / n * rng.uniform(-1, 1, (inner.size, 2))
    mesh = Mesh(pts, cells, element)
    tol = 1e-9
    mesh.add_set("boundary", lambda X: (X[:, 0] < tol) | (X[:, 0] > 1 - tol) | (X[:, 1] < tol) | (X[:, 1] > 1 - tol))
    return mesh


CASES = [("triangle3", None), ("triangle3", 3), ("triangle6", None), ("triangle6", 6)]


@pytest.mark.parametrize("element,order", CASES)
def test_linear_field_reproduced_inside(element, order):
    mesh = distorted_triangles(element)
    assert np.unique(mesh.node_sets["boundary"]).size < mesh.n_nodes  # there are interior nodes to solve for
    H = np.array([[2e-3, -1e-3], [0.5e-3, -3e-3]])
    c = np.array([1e-3, -2e-3])
    bcs = affine_bcs("boundary", lambda t: t * H, c)
    pr = Problem(mesh, LinearElasticSmallStrain(LAMBDA, MU), bcs, quadrature_order=order,
                 stepping=SteppingSettings(dt=1.0, dt_max=1.0))
    res = run(pr)
    assert res.completed
    u_exact = mesh.points @ H.T + c
    err = np.abs(res.steps[-1].u - u_exact).max()
    assert err < 1e-10, err  # u ~ 3e-3 m
    assert res.steps[-1].newton["iterations"] == 1  # linear problem: the predictor is exact
    eps = 0.5 * (H + H.T)
    sig = LAMBDA * np.trace(eps) * np.eye(2) + 2 * MU * eps
    assert np.abs(res.steps[-1].gauss["P"] - sig).max() < 1e-10 * MU
    R = res.steps[-1].reactions["boundary"]
    assert np.abs(R).max() < 1e-9 * MU  # a constant stress on a closed boundary has a zero resultant


@pytest.mark.parametrize("element,order", CASES)
def test_homogeneous_F_gives_constant_stress(element, order):
    mesh = distorted_triangles(element)
    Fh = np.array([[1.25, 0.15], [-0.05, 0.85]])
    bcs = affine_bcs("boundary", lambda t: t * (Fh - np.eye(2)))
    pr = Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, quadrature_order=order,
                 newton=NewtonSettings(rtol=1e-13, atol=1e-9), stepping=SteppingSettings(dt=0.25))
    res = run(pr)
    assert res.completed
    P_exact = NeoHookeCompressible(LAMBDA, MU).stress(Fh[None], False)[0][0]
    last = res.steps[-1]
    assert np.abs(last.gauss["F"] - Fh).max() < 1e-10
    assert np.abs(last.gauss["P"] - P_exact).max() < 1e-10 * np.abs(P_exact).max()
    assert np.abs(last.u - mesh.points @ (Fh - np.eye(2)).T).max() < 1e-10


def test_t6_with_a_one_point_rule_is_refused_as_singular():
    """A rule too weak for T6 (1 point) leaves zero-energy modes: the run stops on a singular K_ff
    instead of returning a wrong field."""
    mesh = distorted_triangles("triangle6")
    bcs = affine_bcs("boundary", lambda t: t * np.array([[2e-3, 0.0], [0.0, -1e-3]]))
    res = run(Problem(mesh, LinearElasticSmallStrain(LAMBDA, MU), bcs, quadrature_order=1,
                      stepping=SteppingSettings(dt=1.0, dt_max=1.0, dt_min=0.5)))
    assert not res.completed  # a singular K_ff (spurious zero-energy modes of the 1-point T6)


@pytest.mark.parametrize("element", ["triangle3", "triangle6"])
def test_rectangle_of_triangles_orientation_area_and_faces(element):
    mesh = rectangle(0.3, 0.2, 3, 2, element, origin=(1.0, -0.1))
    assert mesh.n_elements == 12
    geo = GaussGeometry.build(mesh)
    assert abs(geo.dV.sum() - 0.06) < 1e-15
    assert np.all(geo.dV > 0)
    assert mesh.boundary_edges().shape == (2 * (3 + 2), 2 if element == "triangle3" else 3)
    assert len(mesh.edge_sets["top"]) == 3 and len(mesh.edge_sets["left"]) == 2
    assert np.allclose(mesh.points[mesh.node_sets["corner_origin"]], [[1.0, -0.1]])
    # a clockwise cell is turned counter-clockwise
    cw = mesh.cells.copy()
    cw[0] = cw[0][[0, 2, 1, 5, 4, 3][: cw.shape[1]]]
    assert np.array_equal(Mesh(mesh.points, cw, element).cells, mesh.cells)


@pytest.mark.parametrize("element", ["triangle3", "triangle6"])
def test_lumped_mass_is_positive_and_totals_the_mass(element):
    mesh = distorted_triangles(element)
    geo = GaussGeometry.build(mesh)
    m = lumped_mass(geo.N, geo.dV, mesh.cells, mesh.n_nodes, 2400.0)
    assert np.all(m > 0)
    assert abs(m.sum() / 2 - 2400.0 * geo.dV.sum()) < 1e-9
