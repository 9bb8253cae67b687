"""Dense specimen packing (radius growth to jamming), bonds on its contacts, and the exact
similarity behind ``stress_scale`` (E, c, t and density x s: same motion, stresses x s)."""
import dataclasses

import numpy as np
import pytest

from femdem_rve.params import DemParams
from femdem_rve.specimen import (dog_bone_polygon, polygon_area, prepare_specimen, run_uniaxial,
                                 scale_stresses, square_polygon)
from femdem_rve.specimen.geometry import inside_polygon
from femdem_rve.specimen.packing import bond_pairs

P = DemParams(E=380e9, ks_kn=0.2, friction_deg=30.0, cohesion_Pa=2.5e6, tensile_Pa=1.25e6, bonds=True,
              viscous_zeta=0.2, dt_safety=0.2, dynamic=True)


@pytest.fixture(scope="module")
def dense():
    return prepare_specimen(dog_bone_polygon(), 4e-3, 16e-3, 0.55, 1.0, 3, 0.06)


def test_dense_packing_is_jammed_inside_the_outline(dense):
    """Every disc inside the dog-bone (wall overlaps below 1 % of its radius), disc-disc overlaps
    below 1 % of R1 + R2, disc area fraction above 0.80 (RSA stops near 0.55; a frictionless
    jammed packing of this grading is at about 0.83), growth stopped by jamming."""
    s = dense
    assert s.info["jammed"] and s.info["growth"] > 1.1
    for (a, b), r in zip(s.x, s.radius):
        assert inside_polygon(s.poly, a, b, r * (1 - 1e-2))
    p = bond_pairs(s.x, s.radius, 1.0)
    d = np.linalg.norm(s.x[p[:, 1]] - s.x[p[:, 0]], axis=1)
    rs = s.radius[p[:, 0]] + s.radius[p[:, 1]]
    assert np.all((rs - d) / rs < 1e-2)
    assert s.info["jammed_area_fraction"] > 0.80
    # the discs without a contact (rattlers) are dropped afterwards
    assert s.info["area_fraction_final"] == pytest.approx(np.pi * np.sum(s.radius ** 2) / polygon_area(s.poly))


def test_bonds_are_the_contacts(dense):
    """gamma = 1: the bond list is exactly the touching pairs (d < R1 + R2), every bond at its
    compacted distance (stress-free start), discs without a contact removed; the final
    diameters within 6 % of the nominal 4-16 mm."""
    s = dense
    touching = bond_pairs(s.x, s.radius, 1.0)
    assert np.array_equal(touching, s.bonds)
    np.testing.assert_allclose(s.d0, np.linalg.norm(s.x[s.bonds[:, 1]] - s.x[s.bonds[:, 0]], axis=1), rtol=1e-15)
    assert np.bincount(s.bonds.ravel(), minlength=len(s.radius)).min() >= 1
    assert 2 * len(s.bonds) / len(s.radius) > 3.0
    assert 4e-3 * 0.94 < 2 * s.radius.min() and 2 * s.radius.max() < 16e-3 * 1.06


def test_stress_scale_is_an_exact_similarity():
    """E, c, t and density x 8: same steps and dt, same strains, stresses x 8 (1e-9)."""
    spec = prepare_specimen(square_polygon(0.04), 2e-3, 8e-3, 0.55, 1.05, 5, 0.04)
    kw = dict(mode="compression", velocity=0.05, final_strain=3e-3, n_records=40, stop_fraction=None)
    a = run_uniaxial(spec, P, **kw)
    b = run_uniaxial(spec, P, stress_scale=8.0, **kw)
    assert a.steps == b.steps and a.dt == pytest.approx(b.dt, rel=1e-12)
    np.testing.assert_allclose(b.strain, a.strain, rtol=1e-12)
    np.testing.assert_allclose(b.stress, 8.0 * a.stress, rtol=1e-9, atol=1e-9 * np.abs(b.stress).max())
    assert np.array_equal(a.alive, b.alive) and (~a.alive).sum() > 0
    q = scale_stresses(P, 8.0)
    assert (q.E, q.cohesion_Pa, q.tensile_Pa, q.density) == (8 * P.E, 8 * P.cohesion_Pa, 8 * P.tensile_Pa,
                                                            8 * P.density)
    assert dataclasses.replace(q, E=P.E, cohesion_Pa=P.cohesion_Pa, tensile_Pa=P.tensile_Pa,
                               density=P.density) == P


def test_bad_packing_is_refused():
    with pytest.raises(ValueError, match="packing"):
        prepare_specimen(square_polygon(0.04), 2e-3, 8e-3, 0.55, 1.05, 5, 0.04, packing="hex")
