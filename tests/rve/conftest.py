"""Shared small packings for the RVE tests (session scoped, prepared once)."""
import numpy as np
import pytest

from femdem_rve.packing import prepare_rve
from femdem_rve.params import DemParams


@pytest.fixture(scope="session")
def params_elastic():
    """Constant-stiffness, critically damped parameters (fast, well conditioned)."""
    return DemParams(kn=1e7, ks_kn=0.5, friction_deg=30.0, density=2600.0, dt_safety=0.3,
                     tol_unbalanced=1e-3, tol_stress=1e-5, strain_per_step=2e-5)


@pytest.fixture(scope="session")
def packed(params_elastic):
    """120 discs, 1:2 grading, compacted to p0 = 1e5 Pa."""
    return prepare_rve(120, 1e-3, 2e-3, "uniform", 0.5, 1e5, 3, params_elastic)


def two_disc_state(params, r=(1e-3, 1e-3), gap=1e-4, side=0.1):
    """Two discs on the x axis in a square periodic cell with a given gap [m]."""
    from femdem_rve.packing import make_state
    r = np.asarray(r, float)
    d = r.sum() + gap
    s = np.array([[0.5 - 0.5 * d / side, 0.5], [0.5 + 0.5 * d / side, 0.5]])
    return make_state(r, s, np.eye(2) * side, params)
