"""Contact moments (rolling resistance) in the specimen kernel: the periodic cell's law
(:func:`femdem_rve.contact_law.rolling_moment`) on one pair against its closed form, angular momentum
balance of a free pair, and the option off equal to a zero rolling stiffness (bitwise)."""
import math

import numpy as np
import pytest
from femdem_rve.params import DemParams
from femdem_rve.specimen import prepare_specimen, run_uniaxial, square_polygon
from femdem_rve.kernel_bundles import (Bonds, FrictionalContacts, RollingLaw, SpecimenDiscs, SpecimenLaw, SpecimenRun,
                                       Walls)
from femdem_rve.specimen.kernel import REC_COLS, run_specimen_loop

E = 380e9
R = 3e-3
KS_KN = 0.2
KN = E * 2 * R * R / (R + R)            # [N/m/m]
REFF = R * R / (R + R)                  # [m]


class _Pair:
    """Two discs (radius R, no walls) stepped one ``run_specimen_loop`` step at a time; ``bonded``: one
    unbreakable bond at equilibrium length ``d0`` [m], else a frictional contact; ``roll`` the kernel's
    ``(beta, kr, eta)``."""

    def __init__(self, x, v, omega, mass, inertia, bonded, d0, roll, zeta=0.0, dt=None):
        self.x = np.array(x, float); self.v = np.array(v, float); self.omega = np.array(omega, float)
        self.radius = np.full(2, R)
        self.mass = np.full(2, mass, float); self.inertia = np.full(2, inertia, float)
        self.bonded = bonded
        nb = 1 if bonded else 0
        self.b = (np.zeros(nb, np.int32), np.ones(nb, np.int32), np.ones(nb, np.int64), np.full(nb, d0),
                  np.full(nb, KN), np.full(nb, 1e30), np.full(nb, 1e30), np.zeros(nb), np.zeros(nb),
                  np.ones(nb, np.uint8), -np.ones(nb, np.int64), np.zeros(nb))   # strengths 1e30: never breaks
        self.bmr = np.zeros(nb)
        self.roll = roll
        cap = 16
        self.c = (np.zeros(cap, np.int32), np.zeros(cap, np.int32), np.zeros(cap), np.zeros(cap))
        self.cmr = np.zeros(cap)
        self.counters = np.zeros(6, np.int64)
        self.x_build = self.x.copy()
        self.zeta = zeta
        self.dt = dt if dt is not None else 0.2 * math.sqrt(mass / (E * 2 * R))

    def moment(self):
        """The pair's rolling moment history [N m/m] (the bond's or the contact's)."""
        if self.bonded:
            return float(self.bmr[0])
        return float(self.cmr[0]) if self.counters[1] > 0 else 0.0

    def run(self, n):
        """``n`` steps; returns the moment after each [N m/m]."""
        out = []
        for _ in range(n):
            run_specimen_loop(SpecimenDiscs(self.x, self.v, self.omega, self.radius, self.mass, self.inertia,
                                            self.x_build), Bonds(*self.b, self.bmr), FrictionalContacts(*self.c, self.cmr),
                              Walls(np.zeros((0, 4)), np.zeros((0, 2)), np.zeros((2, 0)), -np.ones(2, np.int64), False),
                              SpecimenLaw(E, KS_KN, math.tan(math.radians(30.0)), 0.0, self.zeta, 0.0, None,
                                          None if self.roll is None else RollingLaw(*self.roll)),
                              SpecimenRun(self.dt, 0.5 * R, 1, 0, np.zeros((1, len(REC_COLS))), self.counters[0] == 0),
                              self.counters)
            out.append(self.moment())
        return np.array(out)

    def angular_momentum(self):
        """sum(m x × v + I omega) about the origin [kg m^2/s/m]."""
        x, v = self.x, self.v
        return float(np.sum(self.mass * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0]) + self.inertia * self.omega))


@pytest.mark.parametrize("bonded", [True, False])
@pytest.mark.parametrize("beta,eta", [(1.0, 0.5), (2.0, 0.2)])
def test_moment_is_kr_dtheta_up_to_the_limit_then_constant(bonded, beta, eta):
    """A pair rolling without slip (spins -w, +w, equal radii: no tangential slip), masses and inertias so
    large that the motion is prescribed, pressed with F_n = kn·1e-5·2R (a bond at a longer equilibrium
    length, or an overlapping contact): M = -kr·Δθ, Δθ = 2w·t, kr = β k_s R_eff², up to
    |M| = η R_eff F_n, then constant; on reversal it unloads with kr from the limit to the opposite
    limit (1e-9 of the limit at every step)."""
    eps = 1e-5
    if bonded:
        d, d0 = 2 * R, 2 * R * (1 + eps)
    else:
        d, d0 = 2 * R * (1 - eps), 0.0
    fn = KN * 2 * R * eps
    kr = beta * KS_KN * KN * REFF ** 2
    mmax = eta * REFF * fn
    dt, n = 1e-7, 400
    w = mmax / (kr * 2 * dt * 0.4 * n)        # [rad/s]: the limit is reached at 0.4 n
    pair = _Pair([[0.0, 0.0], [d, 0.0]], np.zeros((2, 2)), [-w, w], 1e30, 1e30, bonded, d0, (beta, 0.0, eta),
                 dt=dt)
    hist = pair.run(n)
    t = dt * np.arange(1, n + 1)
    expect = np.maximum(-kr * 2 * w * t, -mmax)
    assert np.max(np.abs(hist - expect)) < 1e-9 * mmax
    pair.omega[:] = [w, -w]                   # reversal
    hist2 = pair.run(n)
    expect2 = np.minimum(-mmax + kr * 2 * w * t, mmax)
    assert np.max(np.abs(hist2 - expect2)) < 1e-9 * mmax
    assert hist2[-1] == pytest.approx(mmax, rel=1e-12)


def test_constant_kr_is_used_when_given():
    """roll = (β, kr, η) with kr > 0 uses the constant kr [N m/rad/m] (β ignored)."""
    kr, w, dt = 3e-3, 1e-3, 1e-7
    pair = _Pair([[0.0, 0.0], [2 * R, 0.0]], np.zeros((2, 2)), [-w, w], 1e30, 1e30, True, 2 * R * 1.01,
                 (5.0, kr, 10.0), dt=dt)
    assert pair.run(10)[-1] == pytest.approx(-kr * 2 * w * 10 * dt, rel=1e-9)


def test_free_pair_conserves_angular_momentum():
    """Two bonded discs flying, spinning and vibrating freely (dashpot on; the bond passes through
    tension, where it carries no moment): the total angular momentum sum(m x × v + I ω) is constant to
    1e-12 of sum(I |ω|), while the moment's own impulse is above 1e-3 of it (a moment applied to one disc
    only breaks the balance: checked by mutation)."""
    m = 2600.0 * math.pi * R ** 2
    inertia = 0.5 * m * R ** 2
    om0 = [30.0, -55.0]
    pair = _Pair([[0.0, 0.0], [2 * R * 0.9999, 1e-5]], [[0.01, -0.005], [-0.002, 0.008]], om0, m, inertia,
                 True, 2 * R, (1.0, 0.0, 0.5), zeta=0.2)
    l0 = pair.angular_momentum()
    hist = pair.run(3000)
    scale = float(np.sum(inertia * np.abs(om0)))
    impulse = abs(float(np.sum(hist)) * pair.dt)
    assert impulse > 1e-3 * scale
    assert abs(pair.angular_momentum() - l0) < 1e-12 * scale


@pytest.fixture(scope="module")
def spec():
    return prepare_specimen(square_polygon(0.04), 2e-3, 8e-3, 0.55, 1.05, 5, 0.04)


P = DemParams(E=380e9, ks_kn=0.2, friction_deg=30.0, cohesion_Pa=2.5e6, tensile_Pa=1.25e6, bonds=True,
              viscous_zeta=0.2, dt_safety=0.2, dynamic=True)


def test_off_equals_zero_rolling_stiffness_bitwise(spec):
    """moments off (the moment-free compiled kernel) gives bitwise the run of moments on with β = η = 0;
    with β = 1, η = 1 the run differs and the result carries the moment arrays."""
    import dataclasses

    kw = {"mode": "compression", "velocity": 0.05, "final_strain": 3e-3, "n_records": 50, "clamp_depth": 0.005}
    off = run_uniaxial(spec, P, **kw)
    zero = run_uniaxial(spec, dataclasses.replace(P, moments=True, rolling_beta=0.0, rolling_eta=0.0), **kw)
    on = run_uniaxial(spec, dataclasses.replace(P, moments=True, rolling_beta=1.0, rolling_eta=1.0), **kw)
    assert off.stress.tobytes() == zero.stress.tobytes() and off.x.tobytes() == zero.x.tobytes()
    assert off.bond_moment is None and zero.bond_moment is not None and not np.any(zero.bond_moment)
    assert on.stress.tobytes() != off.stress.tobytes() and np.any(on.bond_moment != 0.0)


def test_bad_rolling_parameters_are_refused(spec):
    import dataclasses

    with pytest.raises(ValueError, match="rolling_eta"):
        run_uniaxial(spec, dataclasses.replace(P, moments=True, rolling_beta=1.0, rolling_eta=-1.0),
                     mode="compression", velocity=0.05, final_strain=1e-4)


def test_compression_scene_with_contact_moments_runs(tmp_path):
    """The compression scene (d_min = 4 mm) with physics.contact_moments runs end to end through
    ``run_specimen_scene``, reports the option, and the moments change the curve (against the same scene
    without them)."""
    import tomllib
    from pathlib import Path

    from femdem_rve.runs.specimen import run_specimen_scene
    from femdem_protocol.scene import scene_adapter

    data = tomllib.loads((Path(__file__).parents[2] / "scenes" / "concrete-compression.toml").read_text())
    data["material"]["d_min"] = 4e-3
    data["output"] = {"figures": False, "vtk": False}
    plain = run_specimen_scene(scene_adapter.validate_python(data), tmp_path / "off")
    data["physics"]["contact_moments"] = True
    data["material"]["contact"].update(rolling_stiffness=1.0, rolling_limit=1.0)
    on = run_specimen_scene(scene_adapter.validate_python(data), tmp_path / "on")
    assert plain["contact_moments"] is None
    assert on["contact_moments"] == {"rolling_stiffness": 1.0, "rolling_limit": 1.0}
    assert on["finite"] and on["peak_stress"] > 0 and on["peak_stress"] != plain["peak_stress"]


def test_moment_study_arguments():
    """``--moments`` parses β:η pairs and 'none', and refuses anything else naming the option."""
    from femdem_studies.concrete.softening import _parse_moments, main

    assert _parse_moments("none, 0.5:1,2:0.2") == [None, (0.5, 1.0), (2.0, 0.2)]
    for bad in ("1", "a:b", "-1:1"):
        with pytest.raises(ValueError):
            _parse_moments(bad)
    with pytest.raises(SystemExit):
        main(["--moments", "1;1"])
