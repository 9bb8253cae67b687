"""Elements, quadrature, assembly consistency, meshes (structured, notched, meshio), boundary averages."""
import json

import numpy as np
import pytest

from femdem_macro.fe import (
    DiscreteSystem, DisplacementBC, ElementQuad4, ElementQuad8, Pressure, Problem, Results, SteppingSettings,
    gauss_line, gauss_square, read_mesh, rectangle, run,
)
from femdem_macro.materials import NeoHookeCompressible

from macro_helpers import LAMBDA, MU, distorted_mesh


@pytest.mark.parametrize("element", [ElementQuad4(), ElementQuad8()], ids=["quad4", "quad8"])
def test_shape_functions(element):
    assert np.abs(element.shape(element.nodes) - np.eye(element.n_nodes)).max() < 1e-15
    xi = 0.8 * gauss_square(3).points
    assert np.abs(element.shape(xi).sum(1) - 1).max() < 1e-15
    assert np.abs(element.gradient(xi).sum(1)).max() < 1e-15
    h = 1e-6
    num = np.stack([(element.shape(xi + d) - element.shape(xi - d)) / (2 * h) for d in (np.array([h, 0]), np.array([0, h]))], -1)
    assert np.abs(num - element.gradient(xi)).max() < 1e-9


def test_quadrature_exactness():
    for n in (2, 3):
        q = gauss_square(n)
        deg = 2 * n - 1
        val = np.sum(q.weights * q.points[:, 0] ** (deg - 1) * q.points[:, 1] ** deg) if deg % 2 else 0
        assert abs(q.weights.sum() - 4) < 1e-14 and abs(val) < 1e-14
        assert abs(np.sum(q.weights * q.points[:, 0] ** (2 * n - 2)) - 2 * 2 / (2 * n - 1)) < 1e-14
    assert abs(np.sum(gauss_line(3).weights * gauss_line(3).points[:, 0] ** 4) - 0.4) < 1e-14


@pytest.mark.parametrize("element,follower", [("quad4", False), ("quad8", False), ("quad8", True)])
def test_stiffness_is_derivative_of_residual(element, follower):
    """K = ∂(f_int − f_ext)/∂u on a distorted mesh at a random state (incl. follower load stiffness)."""
    mesh = distorted_mesh(element)
    mesh.add_set("top", lambda X: X[:, 1] > 1 - 1e-9)
    sy = DiscreteSystem(mesh, [], [Pressure("top", 2e5, follower=follower)])
    m = NeoHookeCompressible(LAMBDA, MU)
    rng = np.random.default_rng(0)
    u = 0.01 * rng.standard_normal(sy.assembler.n_dof)

    def residual(v):
        F = sy.F(v)
        return sy.internal_force(m.evaluate(F, m.initial_state(F.shape[0]), tangent=False).P) - sy.external_force(v, 1.0)

    F = sy.F(u)
    K = sy.assembler.matrix(sy.stiffness_data(m.evaluate(F, m.initial_state(F.shape[0])).A, 1.0)).toarray()
    h = 1e-7
    K_fd = np.column_stack([(residual(u + h * e) - residual(u - h * e)) / (2 * h) for e in np.eye(u.size)])
    assert np.abs(K - K_fd).max() < 1e-6 * np.abs(K).max()
    if follower:
        assert np.abs(K - K.T).max() > 1e-3 * np.abs(K).max()  # open-face load stiffness: not symmetric


def test_notched_beam_mesh():
    mesh = rectangle(0.32, 0.08, 16, 4, "quad8", notch=(0.04, 0.04))
    assert mesh.n_elements == 16 * 4 - 2 * 2
    c = mesh.points[mesh.cells].mean(1)
    assert not np.any((np.abs(c[:, 0] - 0.16) < 0.02) & (c[:, 1] < 0.04))
    assert mesh.edge_sets["notch"].shape == (2 + 2 + 2, 3)  # two faces of 2 edges, a tip of 2 edges
    assert mesh.edge_sets["bottom"].shape == (16 - 2, 3)


def test_meshio_roundtrip(tmp_path):
    """Gmsh 2.2 ASCII written by meshio (physical groups via gmsh:physical + field_data)."""
    import meshio

    src = rectangle(2.0, 1.0, 3, 2, "quad8")
    bottom = src.edge_sets["bottom"]
    tags = [np.full(src.n_elements, 1), np.full(bottom.shape[0], 2)]
    m = meshio.Mesh(np.column_stack([src.points, np.zeros(src.n_nodes)]),
                    [("quad8", src.cells[:, [0, 3, 2, 1, 7, 6, 5, 4]]), ("line3", bottom[:, [1, 0, 2]])],  # cw in file
                    cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags},
                    field_data={"block": np.array([1, 2]), "bottom": np.array([2, 1])})
    path = str(tmp_path / "block.msh")
    meshio.write(path, m, file_format="gmsh22", binary=False)
    mesh = read_mesh(path)
    assert mesh.cell_type == "quad8" and mesh.n_elements == 6
    x = mesh.points[mesh.cells[:, :4]]
    area2 = np.sum(x[:, :, 0] * np.roll(x[:, :, 1], -1, 1) - np.roll(x[:, :, 0], -1, 1) * x[:, :, 1], 1)
    assert np.all(area2 > 0)  # re-oriented counter-clockwise
    assert np.allclose(np.sort(mesh.points[mesh.node_sets["bottom"], 0]), np.linspace(0, 2, 7))
    assert mesh.edge_sets["bottom"].shape == (3, 3)
    assert "block" not in mesh.node_sets  # 2D physical groups are not node sets
    # a uniaxial run on the imported mesh gives the same reaction as on the generated one
    bcs = [DisplacementBC("bottom", 1, 0.0), DisplacementBC(np.array([0]), 0, 0.0),
           DisplacementBC(mesh.nodes_where(lambda X: X[:, 1] > 1 - 1e-9), 1, 0.1)]
    mesh.node_sets["top"] = mesh.nodes_where(lambda X: X[:, 1] > 1 - 1e-9)
    bcs[1] = DisplacementBC(mesh.nodes_where(lambda X: (X[:, 0] < 1e-9) & (X[:, 1] < 1e-9)), 0, 0.0)
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, stepping=SteppingSettings(dt=1.0, dt_max=1.0)))
    ref = run(Problem(src, NeoHookeCompressible(LAMBDA, MU),
                      [DisplacementBC("bottom", 1, 0.0), DisplacementBC("corner_origin", 0, 0.0),
                       DisplacementBC("top", 1, 0.1)], stepping=SteppingSettings(dt=1.0, dt_max=1.0)))
    assert abs(res.steps[-1].reactions["top"][1] / ref.steps[-1].reactions["top"][1] - 1) < 1e-10


def test_boundary_average_F_equals_volume_average():
    mesh = distorted_mesh("quad8")
    sy = DiscreteSystem(mesh, [])
    rng = np.random.default_rng(3)
    u = 0.02 * rng.standard_normal(sy.assembler.n_dof)
    F = sy.F(u)
    dV = sy.geometry.dV.ravel()
    assert np.abs(sy.boundary_average_F(u) - np.einsum("nij,n->ij", F, dV) / dV.sum()).max() < 1e-13


def test_results_json_roundtrip(tmp_path):
    mesh = rectangle(1.0, 1.0, 2, 2, "quad4")
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU),
                      [DisplacementBC("bottom", 1, 0.0), DisplacementBC("corner_origin", 0, 0.0),
                       DisplacementBC("top", 1, -0.1)], acoustic=True, stepping=SteppingSettings(dt=0.5)))
    path = tmp_path / "r.json"
    res.save_json(str(path))
    d = json.loads(path.read_text())
    back = Results.from_dict(d)
    assert np.allclose(back.curve("eps_axial"), res.curve("eps_axial"))
    assert np.allclose(back.curve("reactions", "top", 1), res.curve("reactions", "top", 1))
    assert d["fe_seconds"] > 0 and d["material_seconds"] > 0
    assert set(d["steps"][0]["gauss"]) >= {"P", "sigma", "F", "det_q_min", "theta", "indicator", "elliptic_lost"}
    assert np.array(d["steps"][0]["gauss"]["P"]).shape == (16, 2, 2)
