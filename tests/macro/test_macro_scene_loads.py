"""Scene keys of issue 23 item 7: T3/T6 elements, ``macro.tractions``, ``macro.point_loads``,
``macro.body_force``; Gmsh triangle meshes (written here with meshio) through the scene loader and the
runner with an analytic material; bad input refused naming the field."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest
from scipy.optimize import fsolve

from femdem_macro.fe import Problem, SteppingSettings, rectangle, run
from femdem_macro.materials import lame
from femdem_macro.preflight import preflight
from femdem_macro.runner import execute
from femdem_macro.scene_problem import analytic_material, build_conditions, build_mesh, quadrature_order
from femdem_protocol.scene import SceneError, load_scene, parse_scene

FEMDEM = Path(sys.executable).with_name("femdem")
E, NU = 1.0e7, 0.3
LAM, MU = lame(E, NU)
TWO = {
    "kind": "two-scale",
    "macro": {
        "element": "T6",
        "material": {"model": "neo-hookean", "E": E, "nu": NU},
        "displacements": [{"face": "left", "ux": 0.0}, {"face": "bottom", "uy": 0.0}],
    },
    "solver": {"macro": {"tangent": "exact"}},
}


def scene_with(**macro) -> dict:
    return {**TWO, "macro": {**TWO["macro"], **macro}}


BAD = [
    ("traction-face", scene_with(tractions=[{"face": "rigth", "tx": 1.0}]), "macro.tractions.0.face", "must be one of"),
    ("point-node", scene_with(point_loads=[{"node": "tip", "fy": 1.0}]), "macro.point_loads.0.node", "must be one of"),
    ("point-both", scene_with(point_loads=[{"node": "corner_origin", "at": [0, 0], "fy": 1.0}]),
     "macro.point_loads.0.node", "either node"),
    ("point-neither", scene_with(point_loads=[{"fy": 1.0}]), "macro.point_loads.0.node", "either node"),
    ("body-key", scene_with(body_force={"bz": 1.0}), "macro.body_force.bz", "unknown key"),
    ("traction-nan", scene_with(tractions=[{"face": "top", "ty": float("nan")}]), "macro.tractions.0.ty", "finite"),
    ("t6-3x3", scene_with(quadrature="3x3"), "macro.quadrature", "own triangle rule"),
    ("element", scene_with(element="T4"), "macro.element", "T6"),
]


@pytest.mark.parametrize("data, field, fragment", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_load_keys_are_refused_naming_the_field(data, field, fragment):
    with pytest.raises(SceneError) as info:
        parse_scene(data)
    assert [e.path for e in info.value.errors] == [field], info.value.errors
    assert fragment in info.value.errors[0].message


def test_femdem_validate_exits_2_naming_the_traction(tmp_path):
    (tmp_path / "bad.toml").write_text(
        'kind = "two-scale"\n[macro]\nelement = "T3"\n[[macro.displacements]]\nface = "left"\nux = 0.0\n'
        '[[macro.tractions]]\nface = "nowhere"\ntx = 1.0e3\n'
    )
    out = subprocess.run([str(FEMDEM), "validate", "bad.toml"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2, out
    assert "macro.tractions.0.face" in out.stderr and "Traceback" not in out.stderr


def write_gmsh_bar(path: Path, element: str, L: float = 2.0, H: float = 0.5) -> None:
    """A Gmsh 2.2 mesh of the bar [0, L] × [0, H] in triangles (``triangle`` or ``triangle6``) with
    physical lines left/right/bottom/top, a physical point ``tip`` at (L, H) and a physical surface;
    nodes renumbered at random and every other triangle written clockwise (as a mesher may)."""
    m = rectangle(L, H, 4, 2, "triangle3" if element == "triangle" else "triangle6")
    rng = np.random.default_rng(5)
    perm = rng.permutation(m.n_nodes)  # new id of each node
    pts = np.zeros((m.n_nodes, 3))
    pts[perm, :2] = m.points
    tris = perm[m.cells]
    flip = [0, 2, 1] if element == "triangle" else [0, 2, 1, 5, 4, 3]
    tris[::2] = tris[::2][:, flip]
    line = "line" if element == "triangle" else "line3"
    faces = ["left", "right", "bottom", "top"]
    tip = np.flatnonzero((np.abs(m.points[:, 0] - L) < 1e-12) & (np.abs(m.points[:, 1] - H) < 1e-12))
    blocks = [(line, perm[m.edge_sets[f]]) for f in faces] + [("vertex", perm[tip][:, None]), (element, tris)]
    tags = [np.full(len(b[1]), i + 1) for i, b in enumerate(blocks)]
    mesh = meshio.Mesh(pts, blocks, cell_data={"gmsh:physical": tags, "gmsh:geometrical": tags},
                       field_data={**{f: np.array([i + 1, 1]) for i, f in enumerate(faces)},
                                   "tip": np.array([5, 0]), "body": np.array([6, 2])})
    meshio.write(path, mesh, file_format="gmsh22", binary=False)


def bar_scene(tmp_path: Path, element: str, extra: str) -> Path:
    write_gmsh_bar(tmp_path / "bar.msh", "triangle" if element == "T3" else "triangle6")
    path = tmp_path / "bar.toml"
    path.write_text(f'''kind = "two-scale"
name = "gmsh-bar-{element}"
[macro]
element = "{element}"
[macro.material]
model = "neo-hookean"
E = {E}
nu = {NU}
[macro.mesh]
type = "file"
path = "bar.msh"
[[macro.displacements]]
face = "left"
ux = 0.0
[[macro.displacements]]
face = "bottom"
uy = 0.0
{extra}
[solver.macro]
tangent = "exact"
initial_increment = 0.5
max_increment = 1.0
''')
    return path


def nh_P(l1, l2):
    J = l1 * l2
    return np.array([MU * (l1 - 1 / l1) + LAM * np.log(J) / l1, MU * (l2 - 1 / l2) + LAM * np.log(J) / l2])


@pytest.mark.parametrize("element", ["T3", "T6"])
def test_gmsh_triangle_bar_under_traction_runs_end_to_end(tmp_path, element):
    """``femdem run``'s path (execute) on a Gmsh triangle mesh: the bar stretched by a dead traction
    t_x = 1 MPa is homogeneous, P11 = t_x, P22 = 0 (neo-Hooke, plane strain): u = (λ1 − 1) X, (λ2 − 1) Y
    to 1e-9 relative; the output's VTU has the triangle cells."""
    tx = 1.0e6
    path = bar_scene(tmp_path, element, f'[[macro.tractions]]\nface = "right"\ntx = {tx}\n')
    scene = load_scene(path)
    summary = execute(scene, tmp_path / "out", workers=0, scene_path=path)
    assert summary["completed"]
    l1, l2 = fsolve(lambda x: nh_P(*x) - np.array([tx, 0.0]), [1.1, 0.95], xtol=1e-14)
    vtus = sorted((tmp_path / "out" / "paraview").glob("macro-*.vtu"))
    m = meshio.read(vtus[-1])
    assert m.cells[0].type == ("triangle" if element == "T3" else "triangle6")
    u, X = m.point_data["displacement"][:, :2], m.points[:, :2]
    exact = X * np.array([l1 - 1, l2 - 1])
    assert np.abs(u - exact).max() < 1e-9 * (l1 - 1) * 2.0


@pytest.mark.parametrize("element", ["T3", "T6"])
def test_gmsh_point_load_on_a_physical_point_and_body_force_are_carried_by_the_supports(tmp_path, element):
    """A point load on the physical point ``tip``, one at coordinates, and a body force: the reactions of
    left and bottom balance their sum (x and y) to 1e-9 relative."""
    extra = ('[[macro.point_loads]]\nnode = "tip"\nfx = 2.0e3\nfy = 1.0e3\n'
             '[[macro.point_loads]]\nat = [1.0, 0.5]\nfy = -4.0e3\n'
             '[macro.body_force]\nbx = 1.0e4\nby = -2.4e4\nramp = false\n')
    path = bar_scene(tmp_path, element, extra)
    scene = load_scene(path)
    mesh = build_mesh(scene, tmp_path)
    assert mesh.cell_type == ("triangle3" if element == "T3" else "triangle6")
    assert set(mesh.edge_sets) == {"left", "right", "bottom", "top"} and mesh.node_sets["tip"].size == 1
    bcs, loads = build_conditions(scene, mesh)
    problem = Problem(mesh, analytic_material(scene), bcs, loads, quadrature_order=quadrature_order(scene),
                      stepping=SteppingSettings(dt=0.5, dt_max=1.0))
    res = run(problem)
    assert res.completed
    last = res.steps[-1]
    total = np.array([2.0e3, 1.0e3 - 4.0e3]) + np.array([1.0e4, -2.4e4]) * 2.0 * 0.5  # N per m: loads + b·area
    # per-node reactions R = f_int − f_ext summed over the supported nodes (the corner (0, 0) once)
    system = problem.system()
    R = (system.internal_force(last.gauss["P"]) - system.external_force(last.u.ravel(), last.t)).reshape(-1, 2)
    supported = np.union1d(mesh.node_sets["left"], mesh.node_sets["bottom"])
    assert np.abs(R[supported].sum(axis=0) + total).max() < 1e-9 * np.abs(total).max()
    free = np.setdiff1d(np.arange(mesh.n_nodes), supported)
    assert np.abs(R[free]).max() < 1e-9 * np.abs(total).max()


def test_file_mesh_faces_and_nodes_checked_before_the_run(tmp_path):
    """A face, node set or coordinate the mesh file lacks: preflight names the field (femdem run exits 2)."""
    extra = ('[[macro.tractions]]\nface = "outlet"\ntx = 1.0\n'
             '[[macro.point_loads]]\nnode = "nozzle"\nfx = 1.0\n')
    scene = load_scene(bar_scene(tmp_path, "T6", extra))
    problems = preflight(scene, tmp_path)
    assert [p.path for p in problems] == ["macro.tractions.0.face"]
    scene = load_scene(bar_scene(tmp_path, "T6", '[[macro.point_loads]]\nnode = "nozzle"\nfx = 1.0\n'))
    assert [p.path for p in preflight(scene, tmp_path)] == ["macro.point_loads.0.node"]
    scene = load_scene(bar_scene(tmp_path, "T6", '[[macro.point_loads]]\nat = [1.01, 0.5]\nfx = 1.0\n'))
    problems = preflight(scene, tmp_path)
    assert [p.path for p in problems] == ["macro.point_loads.0.at"] and "nearest" in problems[0].message
    scene = load_scene(bar_scene(tmp_path, "T3", ""))  # the scene says T3, the file has triangle6 cells
    write_gmsh_bar(tmp_path / "bar.msh", "triangle6")
    assert [p.path for p in preflight(scene, tmp_path)] == ["macro.element"]
