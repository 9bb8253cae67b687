"""Implicit macro dynamics (NewtonSettings.dynamics = "newmark"): the lumped mass, the quasi-static
limit of a slow load, and the kinetic energy's 1/T² scaling with the loading time T."""
import numpy as np

from femdem_macro.fe import NewtonSettings, run
from femdem_macro.fe.dynamics import lumped_mass
from femdem_macro.fe.mesh import rectangle
from femdem_macro.fe.kinematics import GaussGeometry
from femdem_macro.materials import NeoHookeCompressible

from macro_helpers import LAMBDA, MU
from test_macro_newton import shear_block

RHO = 2200.0


def _newmark(T):
    return NewtonSettings(rtol=1e-12, atol=1e-8, max_iter=30, dynamics="newmark", density=RHO, loading_time=T)


def test_lumped_mass_is_positive_and_sums_to_the_body_mass():
    for element in ("quad4", "quad8"):
        mesh = rectangle(0.05, 0.1, 2, 3, element)
        geo = GaussGeometry.build(mesh)
        m = lumped_mass(geo.N, geo.dV, mesh.cells, mesh.n_nodes, RHO)
        assert np.all(m > 0)
        # each direction carries the whole mass rho * area (per metre of thickness)
        assert abs(m[0::2].sum() - RHO * 0.05 * 0.1) < 1e-12 * RHO
        assert abs(m[1::2].sum() - RHO * 0.05 * 0.1) < 1e-12 * RHO


def test_slow_loading_gives_the_quasi_static_solution():
    ref = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25))
    dyn = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25, newton=_newmark(1e6)))
    assert dyn.completed and len(dyn.steps) == len(ref.steps)
    scale = np.abs(ref.steps[-1].u).max()
    assert np.abs(dyn.steps[-1].u - ref.steps[-1].u).max() < 1e-8 * scale
    ke = dyn.steps[-1].newton["kinetic_energy"]
    assert 0.0 < ke < 1e-9 * dyn.steps[-1].newton["internal_work"]


def test_kinetic_energy_scales_with_the_inverse_square_of_the_loading_time():
    """Far below the block's lowest eigenfrequency (c = sqrt(mu/rho) ~ 21 m/s over 1 m: ~0.05 s)
    the velocities are u_top/T, so KE(T)/KE(2T) = 4 (a few per cent of oscillation on top)."""
    ke = []
    for T in (10.0, 20.0):
        res = run(shear_block(NeoHookeCompressible(LAMBDA, MU), dt=0.25, newton=_newmark(T)))
        assert res.completed
        ke.append(res.steps[-1].newton["kinetic_energy"])
    assert abs(ke[0] / ke[1] - 4.0) < 0.2, ke
