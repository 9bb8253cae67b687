"""Bond softening (optional cohesive law of the specimens' bonds): a single bonded pair against the
closed-form linear softening law, unloading/reloading of a damaged bond, the brittle law when off, and
the refusal of the option where it is not implemented (periodic RVE scenes)."""
import math

import numpy as np
import pytest
from femdem_rve.contact_law import bond_integrity, pair_force
from femdem_rve.kernel_bundles import Bond, PairBodies, PairKinematics, PairLaw
from femdem_rve.params import DemParams
from femdem_rve.specimen import Specimen, run_uniaxial

E = 380e9
R1, R2 = 4e-3, 2e-3
T, C = 1.25e6, 2.5e6
KN = E * 2 * R1 * R2 / (R1 + R2)          # [N/m/m]
FT = T * 2 * min(R1, R2)                  # tensile resistance [N/m]
U0 = FT / KN                              # elastic limit opening [m]
FSM = C * 2 * min(R1, R2)                 # cohesive (shear) strength [N/m]


def _params(**kw):
    base = dict(E=E, ks_kn=0.2, friction_deg=30.0, viscous_zeta=0.2, dt_safety=0.2, cohesion_Pa=C,
                tensile_Pa=T, bonds=True, viscous=False)
    base.update(kw)
    return DemParams(**base)


def _envelope(u, r):
    """Closed form: F = kn u up to u0, then F_t (1 - (u - u0) / (r u0)), zero from u0 (1 + r) [N/m]."""
    u = np.asarray(u, float)
    up = np.clip(u, 0.0, None)
    return np.where(up <= U0, KN * up, np.clip(FT * (1.0 - (up - U0) / (r * U0)), 0.0, None))


def _pull(softening, final_strain=3e-3):
    """The pair (R1 = 4 mm clamped to the fixed platen, R2 = 2 mm to the moving one) pulled apart at
    1 cm/s: the platens prescribe the opening exactly, the platen force is the bond force."""
    x = np.array([[0.01, R1], [0.01, 2 * R1 + R2]])
    spec = Specimen(poly=np.array([[0, 0], [0.02, 0], [0.02, 0.02], [0, 0.02]], float), x=x,
                    radius=np.array([R1, R2]), bonds=np.array([[0, 1]], np.int32),
                    d0=np.array([R1 + R2]), width=1.0)
    res = run_uniaxial(spec, _params(), mode="tension", velocity=1e-2, final_strain=final_strain, grip="clamp",
                       clamp_depth=0.5 * (2 * R1 + 2 * R2), stop_fraction=None, n_records=3000,
                       softening=softening)
    height = 2 * R1 + 2 * R2
    return -res.strain * height, -res.stress * spec.width, res   # opening [m], bond force [N/m]


@pytest.mark.parametrize("r", [1.0, 4.0])
def test_pulled_pair_follows_linear_softening(r):
    """Force-opening of the pulled pair: peak t 2 min(R1, R2) (1 %), the closed-form envelope at every
    record (1 % of the peak), zero from u0 (1 + r) on, area = F_t u0 (1 + r) / 2 (1 %), bond removed in
    tension."""
    u, f, res = _pull(r)
    assert f.max() == pytest.approx(FT, rel=1e-2)
    assert np.max(np.abs(f - _envelope(u, r))) < 1e-2 * FT
    assert np.all(np.abs(f[u > U0 * (1 + r) * 1.001]) < 1e-9 * FT)
    assert u[-1] > 1.2 * U0 * (1 + r)
    area = float(np.trapezoid(f, u))
    assert area == pytest.approx(0.5 * FT * U0 * (1 + r), rel=1e-2)
    assert not res.alive[0] and res.break_mode[0] == 1
    assert res.bond_kappa[0] >= 1 + r


def test_brittle_when_off_and_identical_before_the_strength():
    """softening=None is the brittle bond (all force lost within one record past the strength);
    with softening the elastic part up to the strength is bitwise the brittle one."""
    _, fb, rb = _pull(None)
    _, fs, rs = _pull(2.0)
    k = int(np.argmax(fb))
    assert fb[k] == pytest.approx(FT, rel=1e-2) and np.all(np.abs(fb[k + 2:]) < 1e-9 * FT)
    assert rb.bond_kappa is None and rs.bond_kappa is not None
    assert fb[:k].tobytes() == fs[:k].tobytes()
    assert np.max(fs[k + 2:]) > 0.5 * FT    # the softening bond still carries load


def _drive(path, soft, shear=False, fn_min=FT, fs_max=FSM, tan_mu=0.0):
    """Drive one bond through ``path`` (openings [m], or tangential slips with ``shear``) calling
    :func:`pair_force` step by step; returns the normal (tension positive) or shear force per point."""
    d0 = R1 + R2
    fs = 0.0
    kappa = 0.0
    prev = 0.0
    out = []
    for p in path:
        lx, ly = (0.0, d0 + p) if not shear else (0.0, d0)
        dux = -(p - prev) if shear else 0.0   # j moves in -x: slip along t = (-n_y, n_x) = (-1, 0)
        act, brk, _fx, _fy, fsc, fnt, _fn_el, _ai, _aj, kappa = pair_force(
            PairKinematics(lx, ly, dux, 0.0, 0.0, 0.0, 0.0), PairBodies(R1, R2, 1.0, 1.0, d0),
            PairLaw(KN, 0.2, tan_mu), Bond(True, fn_min, fs_max, kappa), fs, 1e-6, None, soft)
        assert brk == 0 and act
        fs = fsc
        prev = p
        out.append(-fnt if not shear else fsc)
    return np.array(out), kappa


def test_unloading_and_reloading_of_a_damaged_bond():
    """Open to u0 + w_c / 2, close to zero and into compression, reopen: unloading and reloading
    follow the secant (1 - D) kn with 1 - D = F_env(u_max) / (kn u_max) (reduced stiffness), the
    compression is carried undamaged (kn), the reloaded bond rejoins the envelope at u_max (reduced
    strength) and goes on softening from there (irreversible)."""
    r = 4.0
    wc = r * U0
    umax = U0 + 0.5 * wc
    n = 400
    up = np.linspace(0, umax, n)
    down = np.linspace(umax, -0.5 * U0, n)[1:]
    again = np.linspace(-0.5 * U0, U0 + 0.75 * wc, 2 * n)[1:]
    f, kappa = _drive(np.concatenate([up, down, again]), r)
    f_up, f_down, f_again = f[:n], f[n:2 * n - 1], f[2 * n - 1:]
    fenv = float(_envelope(umax, r))
    sec = fenv / umax
    assert np.allclose(f_up, _envelope(up, r), rtol=1e-9, atol=1e-9 * FT)
    assert sec == pytest.approx(KN * bond_integrity(umax / U0, r), rel=1e-9) and sec < 0.2 * KN
    t = down > 0
    assert np.allclose(f_down[t], sec * down[t], rtol=1e-9, atol=1e-9 * FT)
    assert np.allclose(f_down[~t], KN * down[~t], rtol=1e-9)
    back = (again > 0) & (again <= umax)
    assert np.allclose(f_again[back], sec * again[back], rtol=1e-9, atol=1e-9 * FT)
    beyond = again > umax * (1 + 1e-9)
    assert np.allclose(f_again[beyond], _envelope(again[beyond], r), rtol=1e-9, atol=1e-9 * FT)
    assert f_again.max() == pytest.approx(fenv, rel=1e-2) and fenv < 0.7 * FT
    assert kappa == pytest.approx((U0 + 0.75 * wc) / U0, rel=1e-12)


def test_shear_softening_without_friction():
    """Pure slip (no friction): the shear force rises with ks to c 2 min(R1, R2) and falls linearly to
    zero over r times the elastic slip c 2 min(R1, R2) / ks; the bond is removed in shear after that."""
    r = 2.0
    ks = 0.2 * KN
    fsm = FSM
    us0 = fsm / ks
    path = np.linspace(0, us0 * (1 + r) * 0.999, 600)
    f, kappa = _drive(path, r, shear=True)
    env = np.where(path <= us0, ks * path, fsm * (1 - (path - us0) / (r * us0)))
    assert np.allclose(np.abs(f), env, rtol=1e-6, atol=1e-9 * fsm)
    d0 = R1 + R2
    out = pair_force(PairKinematics(0.0, d0, -0.01 * us0, 0.0, 0.0, 0.0, 0.0), PairBodies(R1, R2, 1.0, 1.0, d0),
                     PairLaw(KN, 0.2, 0.0), Bond(True, FT, fsm, kappa), f[-1], 1e-6, None, r)
    assert out[1] == 2 and out[9] >= 1 + r


def test_softening_refused_for_periodic_scenes_and_without_bonds():
    from femdem_protocol.scene import scene_adapter

    biax = {"kind": "dem", "loading": {"type": "biaxial"}, "physics": {"bonds": True},
            "material": {"contact": {"cohesion": 1e6, "tensile_strength": 5e5, "softening_ratio": 3.0}}}
    with pytest.raises(ValueError, match="material.contact.softening_ratio"):
        scene_adapter.validate_python(biax)
    spec = {"kind": "dem", "loading": {"type": "uniaxial-platen"}, "physics": {"bonds": False},
            "material": {"contact": {"softening_ratio": 3.0}}}
    with pytest.raises(ValueError, match="material.contact.softening_ratio"):
        scene_adapter.validate_python(spec)
    spec["physics"]["bonds"] = True
    spec["material"]["contact"].update(cohesion=1e6, tensile_strength=5e5)
    assert scene_adapter.validate_python(spec).material.contact.softening_ratio == 3.0
    with pytest.raises(ValueError, match="softening"):
        run_uniaxial(Specimen(np.zeros((3, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2), np.int32),
                              np.zeros(0), 1.0), _params(), mode="tension", velocity=1e-2, final_strain=1e-3,
                     softening=0.0)
    assert math.isfinite(bond_integrity(1.0 + 3.0, 3.0))


def test_tension_scene_with_softening_runs(tmp_path):
    """The tension scene with material.contact.softening_ratio (d_min = 4 mm) runs end to end through
    ``run_specimen_scene`` and reports the option and the damaged bonds."""
    import tomllib
    from pathlib import Path

    from femdem_rve.runs.specimen import run_specimen_scene
    from femdem_protocol.scene import scene_adapter

    data = tomllib.loads((Path(__file__).parents[2] / "scenes" / "concrete-tension.toml").read_text())
    data["material"]["d_min"] = 4e-3
    data["material"]["contact"]["softening_ratio"] = 3.0
    data["output"] = {"figures": False, "vtk": False}
    summary = run_specimen_scene(scene_adapter.validate_python(data), tmp_path)
    assert summary["softening_ratio"] == 3.0 and summary["finite"] and summary["peak_stress"] > 0
    assert summary["damaged_intact_bonds"] >= 0 and (tmp_path / "results.json").exists()
