"""Invariances of the specimen engine: determinism, and the dynamic similarity behind mass
scaling (masses x s^2 at velocity v == true masses at velocity s v, same step sequence)."""
import numpy as np
import pytest

from femdem_rve.params import DemParams
from femdem_rve.specimen import prepare_specimen, run_uniaxial, square_polygon

P = DemParams(E=380e9, ks_kn=0.2, friction_deg=30.0, cohesion_Pa=2.5e6, tensile_Pa=1.25e6, bonds=True,
              viscous_zeta=0.2, dt_safety=0.2, dynamic=True)


@pytest.fixture(scope="module")
def spec():
    return prepare_specimen(square_polygon(0.04), 2e-3, 8e-3, 0.55, 1.05, 5, 0.04)


def test_deterministic(spec):
    a = run_uniaxial(spec, P, mode="compression", velocity=0.05, final_strain=3e-3, n_records=50)
    b = run_uniaxial(spec, P, mode="compression", velocity=0.05, final_strain=3e-3, n_records=50)
    assert a.stress.tobytes() == b.stress.tobytes()
    assert np.array_equal(a.alive, b.alive)


def test_mass_scaling_is_a_velocity_change(spec):
    """mass_scale = 4 at v gives the stress-strain curve of mass_scale = 1 at 2 v (1e-6 of the peak)."""
    a = run_uniaxial(spec, P, mode="compression", velocity=0.05, final_strain=3e-3, mass_scale=4.0,
                     n_records=50, stop_fraction=None)
    b = run_uniaxial(spec, P, mode="compression", velocity=0.10, final_strain=3e-3, n_records=50,
                     stop_fraction=None)
    assert a.steps == b.steps
    assert a.dt == pytest.approx(2 * b.dt, rel=1e-12)
    np.testing.assert_allclose(a.strain, b.strain, rtol=1e-9)
    np.testing.assert_allclose(a.stress, b.stress, atol=1e-6 * np.abs(b.stress).max())


def test_contact_buffer_growth_gives_the_same_run(spec, monkeypatch):
    """A too small initial contact buffer is grown on overflow without changing the result."""
    import femdem_rve.specimen.driver as drv

    ref = run_uniaxial(spec, P, mode="compression", velocity=0.05, final_strain=3e-3, n_records=30,
                       stop_fraction=None)
    real_zeros = np.zeros
    calls = {"n": 0}

    def small(shape, *a, **k):  # the first four buffers (ci, cj, cfs, cfn) get 8 slots
        if isinstance(shape, int) and shape == 8 * len(spec.radius) + 64 and calls["n"] < 4:
            calls["n"] += 1
            return real_zeros(8, *a, **k)
        return real_zeros(shape, *a, **k)

    monkeypatch.setattr(drv.np, "zeros", small)
    got = run_uniaxial(spec, P, mode="compression", velocity=0.05, final_strain=3e-3, n_records=30,
                       stop_fraction=None)
    monkeypatch.undo()
    assert calls["n"] == 4
    assert got.steps == ref.steps
    np.testing.assert_allclose(got.stress[-5:], ref.stress[-5:], rtol=1e-12)
