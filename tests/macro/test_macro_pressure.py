"""Pressure loads (dead and follower) and reactions: equilibrium and closed forms."""
import numpy as np
import pytest
from scipy.optimize import fsolve

from femdem_macro.fe import NewtonSettings, Pressure, Problem, SteppingSettings, fixed, rectangle, roller, run
from femdem_macro.materials import NeoHookeCompressible

from macro_helpers import LAMBDA, MU, convergence_rates

P0 = 3e5  # Pa


def nh_P(l1, l2):
    J = l1 * l2
    return np.array([MU * (l1 - 1 / l1) + LAMBDA * np.log(J) / l1, MU * (l2 - 1 / l2) + LAMBDA * np.log(J) / l2])


@pytest.mark.parametrize("element", ["quad4", "quad8"])
@pytest.mark.parametrize("follower", [False, True])
def test_homogeneous_compression_by_pressure(element, follower):
    L, H = 2.0, 1.0
    mesh = rectangle(L, H, 3, 2, element)
    bcs = roller("left", 0) + roller("bottom", 1)
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, [Pressure("top", P0, follower=follower)],
                      newton=NewtonSettings(rtol=1e-13, atol=1e-9), stepping=SteppingSettings(dt=0.25)))
    assert res.completed
    last = res.steps[-1]
    if follower:  # Cauchy sigma22 = -p, sigma11 = 0  <=>  P11 = 0, P22 = -p l1
        l1, l2 = fsolve(lambda x: nh_P(*x) - np.array([0.0, -P0 * x[0]]), [1.0, 0.9], xtol=1e-13)
    else:  # nominal P22 = -p
        l1, l2 = fsolve(lambda x: nh_P(*x) - np.array([0.0, -P0]), [1.0, 0.9], xtol=1e-13)
    assert np.abs(last.gauss["F"] - np.diag([l1, l2])).max() < 1e-8
    # equilibrium: the bottom reaction carries the pressure resultant (dead: p L; follower: p l1 L)
    expected = P0 * L * (l1 if follower else 1.0)
    assert abs(last.reactions["bottom"][1] / expected - 1) < 1e-10
    assert abs(last.reactions["bottom"][0]) < 1e-10 * expected
    assert abs(last.reactions["top"]).max() < 1e-7 * expected  # free nodes: f_int = f_ext
    if follower:
        assert abs(last.sigma_avg[1, 1] / -P0 - 1) < 1e-8


@pytest.mark.parametrize("follower", [False, True])
def test_frictional_base_equilibrium_and_quadratic_rate(follower):
    """Non-homogeneous: block on a fully fixed base; the load stiffness keeps Newton quadratic."""
    L = 1.0
    mesh = rectangle(L, 1.0, 4, 4, "quad8")
    bcs = fixed("bottom")
    P = 1e5  # well below the limit load (~0.8·4e5 here), where the Newton constant C blows up
    res = run(Problem(mesh, NeoHookeCompressible(LAMBDA, MU), bcs, [Pressure("top", P, follower=follower),
                                                                   Pressure("right", 0.5 * P, follower=follower)],
                      newton=NewtonSettings(rtol=1e-14, atol=1e-8, max_iter=30),
                      stepping=SteppingSettings(dt=0.5, dt_max=0.5)))
    assert res.completed
    last = res.steps[-1]
    x = mesh.points + last.u
    Rot = np.array([[0.0, 1.0], [-1.0, 0.0]])
    # resultant of pressure p on a boundary chain from x_a to x_b (ccw): −p R (x_b − x_a)
    top_ends = (np.array([L, 1.0]), np.array([0.0, 1.0]))
    right_ends = (np.array([L, 0.0]), np.array([L, 1.0]))

    def corner(X0):
        i = np.argmin(np.linalg.norm(mesh.points - X0, axis=1))
        return (x if follower else mesh.points)[i]

    f_top = -P * Rot @ (corner(top_ends[1]) - corner(top_ends[0]))
    f_right = -0.5 * P * Rot @ (corner(right_ends[1]) - corner(right_ends[0]))
    total = last.reactions["bottom"]
    assert np.abs(total + f_top + f_right).max() < 1e-9 * P
    for step in res.steps:
        r = np.array(step.newton["residuals"])
        rates = convergence_rates(r[r > 1e-12 * MU])
        assert rates[-1] >= 1.8, (r, rates)
