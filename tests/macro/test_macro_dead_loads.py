"""Dead loads (traction vectors, point loads, body force) against closed forms, on Q4, Q8, T3 and T6.

Small-strain linear elasticity (``LinearElasticSmallStrain``, plane strain): the FE problem is linear,
so the closed forms hold to round-off where the exact field lies in the element space.
"""
import numpy as np
import pytest

from femdem_macro.fe import (
    BodyForce,
    DisplacementBC,
    PointLoad,
    Problem,
    Program,
    SteppingSettings,
    Traction,
    fixed,
    rectangle,
    roller,
    run,
)
from femdem_macro.fe.dead_loads import traction_vector
from femdem_macro.fe.element_quad import ElementLine3
from femdem_macro.fe.kinematics import GaussGeometry
from femdem_macro.fe.quadrature import gauss_line
from femdem_macro.materials import LinearElasticSmallStrain, lame

E, NU = 2.0e7, 0.3  # Pa, -
LAM, MU = lame(E, NU)
ELEMENTS = ["quad4", "quad8", "triangle3", "triangle6"]
ONE_STEP = SteppingSettings(dt=1.0, dt_max=1.0)


def solve(mesh, bcs, loads, **kw):
    res = run(Problem(mesh, LinearElasticSmallStrain(LAM, MU), bcs, loads, stepping=ONE_STEP, **kw))
    assert res.completed
    return res.steps[-1]


@pytest.mark.parametrize("element", ELEMENTS)
def test_bar_under_end_traction(element):
    """Bar on rollers (left u_x = 0, bottom u_y = 0), traction (σ, 0) on the right end: plane strain
    u_x(L) = σ L (1 − ν²) / E, u_y(H) = −ν (1 + ν) σ H / E; the left reaction is −σ H."""
    L, H, sigma = 2.0, 0.5, 1.0e4
    mesh = rectangle(L, H, 6, 2, element)
    last = solve(mesh, roller("left", 0) + roller("bottom", 1), [Traction("right", (sigma, 0.0))])
    u = last.u
    exact_x = mesh.points[:, 0] * sigma * (1 - NU**2) / E
    exact_y = -mesh.points[:, 1] * NU * (1 + NU) * sigma / E
    scale = sigma * L / E
    assert np.abs(u[:, 0] - exact_x).max() < 1e-10 * scale
    assert np.abs(u[:, 1] - exact_y).max() < 1e-10 * scale
    assert abs(last.reactions["left"][0] / (-sigma * H) - 1) < 1e-12


@pytest.mark.parametrize("element", ELEMENTS)
def test_traction_vectors_on_two_faces_give_the_biaxial_state(element):
    """Tractions (t_x, 0) on the right and (0, t_y) on the top of a block on rollers: σ = diag(t_x, t_y)."""
    tx, ty = 3.0e4, -1.0e4
    mesh = rectangle(1.0, 0.8, 3, 3, element, origin=(0.5, 0.2))
    x0, y0 = 0.5, 0.2
    bcs = roller("left", 0) + roller("bottom", 1)
    last = solve(mesh, bcs, [Traction("right", (tx, 0.0)), Traction("top", (0.0, ty))])
    sig_zz = NU * (tx + ty)  # plane strain
    eps_x = (tx - NU * (ty + sig_zz)) / E
    eps_y = (ty - NU * (tx + sig_zz)) / E
    exact = np.column_stack([(mesh.points[:, 0] - x0) * eps_x, (mesh.points[:, 1] - y0) * eps_y])
    assert np.abs(last.u - exact).max() < 1e-10 * abs(tx) / E
    assert np.abs(last.gauss["P"] - np.diag([tx, ty])).max() < 1e-9 * abs(tx)


def test_inclined_traction_resultant():
    """A traction vector (t_x, t_y) on a face of length l puts the nodal forces t l on it, for every
    edge type (2- and 3-node edges, straight): Σ f = t l, and on a 3-node edge 1/6, 1/6, 2/3 of it."""
    line = ElementLine3()
    q = gauss_line(3)
    X = np.array([[0.0, 0.0], [0.0, 2.0], [0.0, 1.0]])  # end, end, middle
    t = np.array([3.0, -4.0])
    f = traction_vector(X, np.array([[0, 1, 2]]), line.shape(q.points), line.gradient(q.points), q.weights, t)
    assert np.allclose(f, np.outer([1 / 6, 1 / 6, 2 / 3], 2.0 * t), rtol=0, atol=1e-14)


@pytest.mark.parametrize("element", ELEMENTS)
def test_column_under_its_own_weight(element):
    """Confined column (u_x = 0 on both sides, u_y = 0 at the base) under b = (0, −ρg):
    σ_yy = −ρg (H − y), u_y(y) = −(ρg / M) (H y − y²/2) with M = λ + 2μ; the base carries ρ g W H.
    Quadratic in y: exact at every node for Q8/T6 (in the element space) and Q4 (1-D nodal
    exactness); T3's diagonals make its field two-dimensional: its RMS nodal error falls as h²."""
    W, H, rho, g = 0.4, 3.0, 2400.0, 9.81
    M = LAM + 2 * MU
    scale = rho * g * H**2 / (2 * M)
    bcs = roller("left", 0) + roller("right", 0) + roller("bottom", 1)
    rms = []
    for k in (1, 2, 4) if element == "triangle3" else (1,):
        mesh = rectangle(W, H, 2 * k, 6 * k, element)
        last = solve(mesh, bcs, [BodyForce((0.0, -rho * g))])
        y = mesh.points[:, 1]
        err = last.u[:, 1] + (rho * g / M) * (H * y - 0.5 * y**2)
        rms.append(np.sqrt(np.mean(err**2)))
        assert abs(last.reactions["bottom"][1] / (rho * g * W * H) - 1) < 1e-12  # equilibrium, any mesh
    if element == "triangle3":
        rates = np.log2(np.array(rms[:-1]) / rms[1:])
        assert np.all(rates > 1.9), rates
        assert rms[0] < 1e-2 * scale
        return
    assert np.abs(err).max() < 1e-10 * scale
    assert np.abs(last.u[:, 0]).max() < 1e-12 * scale
    if element in ("quad8", "triangle6"):  # σ_yy is linear: exact at the Gauss points
        Yq = GaussGeometry.build(mesh).X.reshape(-1, 2)[:, 1]
        assert np.abs(last.gauss["P"][:, 1, 1] + rho * g * (H - Yq)).max() < 1e-9 * rho * g * H


@pytest.mark.parametrize("element", ELEMENTS)
def test_point_load_is_carried_by_the_support(element):
    """A cantilever fixed on the left with a point force at its free top corner: the reactions
    balance the force and its moment (P is symmetric in small-strain elasticity)."""
    L, H = 2.0, 0.4
    mesh = rectangle(L, H, 8, 2, element)
    tip = int(np.flatnonzero((np.abs(mesh.points[:, 0] - L) < 1e-12) & (np.abs(mesh.points[:, 1] - H) < 1e-12))[0])
    F = np.array([250.0, -1.0e3])  # N per m of thickness
    thickness = 0.05  # m: the nodal force is F · thickness, as the internal forces
    problem = Problem(mesh, LinearElasticSmallStrain(LAM, MU), fixed("left"), [PointLoad(np.array([tip]), tuple(F))],
                      stepping=ONE_STEP, thickness=thickness)
    res = run(problem)
    assert res.completed
    last = res.steps[-1]
    assert np.abs(last.reactions["left"] + F * thickness).max() < 1e-9 * np.abs(F).max() * thickness
    # per-node reactions R = f_int − f_ext (the record keeps their sums): their moment about the
    # origin is minus the load's
    system = problem.system()
    R = (system.internal_force(last.gauss["P"]) - system.external_force(last.u.ravel(), 1.0)).reshape(-1, 2)
    left = mesh.node_sets["left"]
    X = mesh.points[left]
    moment = np.sum(X[:, 0] * R[left, 1] - X[:, 1] * R[left, 0])
    load_moment = (L * F[1] - H * F[0]) * thickness
    assert abs(moment + load_moment) < 1e-9 * abs(load_moment)
    free = np.setdiff1d(np.arange(mesh.n_nodes), left)
    assert np.abs(R[free]).max() < 1e-9 * np.abs(F).max() * thickness  # equilibrium at the free nodes
    assert last.u[tip, 1] < 0  # the tip goes down


def test_point_load_on_a_node_set_is_shared_and_ramps():
    """F on a set of k nodes puts F/k on each; the load follows its program (here held, then released)."""
    mesh = rectangle(1.0, 1.0, 2, 2, "triangle6")
    prog = Program((0.0, 1.0, 2.0), (0.0, 1.0, 0.0))
    top = mesh.node_sets["top"]
    res = run(Problem(mesh, LinearElasticSmallStrain(LAM, MU), roller("bottom", 1) + roller("left", 0),
                      [PointLoad("top", (0.0, -500.0), program=prog)],
                      stepping=SteppingSettings(t_end=2.0, dt=0.5, dt_max=0.5)))
    assert res.completed
    ts = [s.t for s in res.steps]
    assert 1.0 in ts  # the step ends on the program's kink
    at1 = res.steps[ts.index(1.0)]
    assert abs(at1.reactions["bottom"][1] - 500.0) < 1e-9 * 500
    assert np.abs(res.steps[-1].u).max() < 1e-15  # unloaded at t = 2
    assert top.size == 5


def test_exact_cantilever_convergence_t6_beats_t3():
    """Timoshenko and Goodier's cantilever: parabolic shear traction on the free end x = 0, the exact
    displacement prescribed on x = L (plane strain). Max nodal error against the closed form falls
    with h² for T3 (once past its coarse, stiff meshes) and faster than h³ for T6; T6 on the coarsest
    mesh (8×2 cells, 0.06 % of the tip deflection) beats T3 on the finest (64×16 cells)."""
    L, c, P = 4.0, 0.5, 1.0e3
    Ep, nup = E / (1 - NU**2), NU / (1 - NU)
    G, In = E / (2 * (1 + NU)), 2 * c**3 / 3

    def exact(X):
        x, y = X[:, 0], X[:, 1]
        u = (-P * x**2 * y / (2 * Ep * In) - nup * P * y**3 / (6 * Ep * In) + P * y**3 / (6 * In * G)
             + (P * L**2 / (2 * Ep * In) - P * c**2 / (2 * In * G)) * y)
        v = (nup * P * x * y**2 / (2 * Ep * In) + P * x**3 / (6 * Ep * In) - P * L**2 * x / (2 * Ep * In)
             + P * L**3 / (3 * Ep * In))
        return np.column_stack([u, v])

    def shear(X):  # t = σ·n on x = 0 (n = −e_x): (0, P (c² − y²) / 2I), resultant P
        return np.column_stack([np.zeros(len(X)), P * (c**2 - X[:, 1] ** 2) / (2 * In)])

    errors = {}
    for element in ("triangle3", "triangle6"):
        errs = []
        for k in (1, 2, 4, 8) if element == "triangle3" else (1, 2, 4):
            mesh = rectangle(L, 2 * c, 8 * k, 2 * k, element, origin=(0.0, -c))
            bcs = [DisplacementBC("right", i, (lambda i: lambda t, X: t * exact(X)[:, i])(i)) for i in range(2)]
            last = solve(mesh, bcs, [Traction("left", shear)])
            errs.append(np.abs(last.u - exact(mesh.points)).max())
        errors[element] = np.array(errs)
    tip = P * L**3 / (3 * Ep * In)
    rates = {el: np.log2(e[:-1] / e[1:]) for el, e in errors.items()}
    assert rates["triangle3"][-1] > 1.85 and np.all(np.diff(rates["triangle3"]) > 0), rates
    assert np.all(rates["triangle6"] > 2.9), rates
    assert errors["triangle6"][0] < errors["triangle3"][-1]
    assert errors["triangle6"][-1] < 1e-3 * tip
