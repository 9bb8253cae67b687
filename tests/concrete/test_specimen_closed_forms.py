"""Closed forms of the bounded-specimen engine: a disc pressed by a platen, a bonded pair
pulled apart, force balance and geometry."""

import numpy as np
import pytest

from femdem_rve.params import DemParams
from femdem_rve.specimen import Specimen, dog_bone_polygon, polygon_area, run_uniaxial, square_polygon
from femdem_rve.specimen.geometry import inside_polygon, width_at
from femdem_rve.specimen.packing import bond_pairs, fill_polygon

E = 380e9


def _params(**kw):
    base = dict(E=E, ks_kn=0.2, friction_deg=30.0, viscous_zeta=0.2, dt_safety=0.2)
    base.update(kw)
    return DemParams(**base)


def test_disc_pressed_by_platen_force_is_kn_delta():
    """One disc (R = 5 mm) between two walls, the top platen moves down by delta.  Each
    disc-wall contact has kn = 2 E R and overlaps delta / 2 (two springs in series), so the
    platen force is F = kn delta / 2; slow loading keeps the dashpot share below 0.1 % (0.5 %)."""
    r = 5e-3
    spec = Specimen(poly=square_polygon(2 * r), x=np.array([[r, r]]), radius=np.array([r]),
                    bonds=np.zeros((0, 2), np.int32), d0=np.zeros(0), width=2 * r)
    p = _params(viscous_zeta=1.0)
    delta = 2e-7
    res = run_uniaxial(spec, p, mode="compression", velocity=1e-5, final_strain=delta / (2 * r),
                       grip="wall", stop_fraction=None, n_records=50)
    F = res.stress[-1] * spec.width  # mean of the two platen forces [N/m]
    kn = 2 * E * r
    delta_run = res.strain[-1] * 2 * r
    assert delta_run == pytest.approx(delta, rel=1e-2)
    assert F == pytest.approx(kn * delta_run / 2, rel=5e-3)


def test_bonded_pair_breaks_at_tensile_resistance():
    """Two bonded discs, the lower clamped to the fixed platen, the upper to the moving one:
    the peak force is the tensile resistance t 2 min(R1, R2) (1 %), then it drops to zero."""
    r1, r2 = 4e-3, 2e-3
    x = np.array([[0.01, r1], [0.01, 2 * r1 + r2]])
    spec = Specimen(poly=np.array([[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02]], float), x=x,
                    radius=np.array([r1, r2]), bonds=np.array([[0, 1]], np.int32),
                    d0=np.array([r1 + r2]), width=1.0)
    t = 1.25e6
    p = _params(cohesion_Pa=2.5e6, tensile_Pa=t, bonds=True, viscous=False)
    res = run_uniaxial(spec, p, mode="tension", velocity=1e-2, final_strain=1e-3, grip="clamp",
                       clamp_depth=0.5 * (2 * r1 + 2 * r2), stop_fraction=None, n_records=2000)
    peak = -res.stress.min() * spec.width
    assert peak == pytest.approx(t * 2 * min(r1, r2), rel=1e-2)
    assert abs(res.stress[-1]) < 1e-9
    assert not res.alive[0] and res.break_mode[0] == 1


def test_unbreakable_network_is_linear_elastic():
    """Small square with unbreakable bonds under slow loading: no bond breaks and the platen
    stress grows linearly with strain (secant moduli at half and full load within 10 %)."""
    rng = np.random.default_rng(3)
    poly = square_polygon(0.03)
    x, r, _ = fill_polygon(poly, 2e-3, 6e-3, 0.55, rng)
    pairs = bond_pairs(x, r, 2.0)
    from femdem_rve.specimen.packing import remove_unbonded

    x, r, pairs, _ = remove_unbonded(x, r, pairs)
    d0 = np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1)
    spec = Specimen(poly, x, r, pairs, d0, 0.03)
    p = _params(cohesion_Pa=1e9, tensile_Pa=1e9, bonds=True)
    res = run_uniaxial(spec, p, mode="compression", velocity=0.01, final_strain=5e-4,
                       stop_fraction=None, n_records=20)
    assert np.all(np.isfinite(res.stress))
    assert res.stress[-1] > 0
    assert res.broken[-1] == 0
    # elastic network: the stress grows linearly with strain (secant moduli within 10 %)
    k1 = res.stress[len(res.stress) // 2] / res.strain[len(res.stress) // 2]
    k2 = res.stress[-1] / res.strain[-1]
    assert k2 == pytest.approx(k1, rel=0.1)


def test_geometry_dog_bone_and_rsa():
    poly = dog_bone_polygon()
    assert polygon_area(poly) == pytest.approx(2 * 0.03 * 0.10 + 2 * 0.025 * 0.08 + 0.04 * 0.06)
    assert width_at(poly, 0.075) == pytest.approx(0.06)
    assert width_at(poly, 0.01) == pytest.approx(0.10)
    assert not inside_polygon(poly, 0.01, 0.075, 1e-3)  # outside the neck
    x, r, info = fill_polygon(square_polygon(0.05), 2e-3, 8e-3, 0.55, np.random.default_rng(0))
    assert info["area_fraction"] == pytest.approx(0.55, abs=0.01)
    d = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(len(r))
    assert np.all(d >= (r[:, None] + r[None]) * (1 - 1e-12))
    assert np.all((x - r[:, None] >= 0) & (x + r[:, None] <= 0.05))


def test_bonded_pair_breaks_in_shear_at_cohesion():
    """Two bonded discs side by side (normal almost horizontal), one glued to each platen, the top
    platen moves up: pure shear; without friction the peak platen force is c 2 min(R1, R2) (1 %)."""
    r, dy = 5e-3, 5e-5
    x = np.array([[0.01, r], [0.02, r + dy]])
    spec = Specimen(poly=np.array([[0, 0], [0.03, 0], [0.03, 0.02], [0, 0.02]], float), x=x,
                    radius=np.array([r, r]), bonds=np.array([[0, 1]], np.int32),
                    d0=np.array([np.hypot(0.01, dy)]), width=1.0)
    c = 2.5e6
    p = _params(cohesion_Pa=c, tensile_Pa=1.25e6, bonds=True, viscous=False, friction_deg=0.0)
    res = run_uniaxial(spec, p, mode="tension", velocity=1e-2, final_strain=1e-2, grip="clamp",
                       clamp_depth=r + dy / 2, stop_fraction=None, n_records=4000)
    peak = -res.stress.min() * spec.width
    assert peak == pytest.approx(c * 2 * r, rel=1e-2)
    assert not res.alive[0] and res.break_mode[0] == 2
