"""Servo biaxial driver, job wrapper, sieve sampling, paper grading preparation."""
import dataclasses

import numpy as np
import pytest

from femdem_rve.job import run_increment, run_job
from femdem_rve.mixed import run_mixed
from femdem_rve.sieve import fuller_curve, sample_diameters
from femdem_rve.snapshot import decode, encode


def test_biaxial_servo_holds_lateral_stress(packed, params_elastic):
    st = packed.copy()
    p0 = -0.5 * np.trace(st.sigma)
    curve = run_mixed(st, params_elastic, axial_strain_rate=-2.0, sigma_lateral=p0,
                      final_strain=-0.01, record_every=200)
    # the last record lies at most record_every steps before the end
    assert curve["strain_axial"][-1] == pytest.approx(-0.01, abs=200 * 2.0 * curve["dt"] + 1e-6)
    assert curve["lateral_error_max"] < 0.05           # stated servo tolerance: 5 %
    assert np.max(np.abs(curve["sigma_shear"][5:])) < 0.05 * p0
    # axial compression: deviator grows from 0
    q = curve["sigma_lateral"] - curve["sigma_axial"]
    assert q[-1] > 0.1 * p0 and q[-1] > 5 * abs(q[0])
    assert np.all(np.diff(curve["strain_axial"]) < 0)


def test_biaxial_servo_shear_strain_control(packed, params_elastic):
    """shear = "strain": L_xy = L_yx = 0, so F stays diagonal (to rounding of F = h h0^-1: the
    prepared cell is not a rectangle) while σ_xx is held; the default shear = "stress" lets the cell shear."""
    p0 = -0.5 * np.trace(packed.sigma)
    curves = {}
    for mode in ("strain", "stress"):
        st = packed.copy()
        curves[mode] = run_mixed(st, params_elastic, axial_strain_rate=-2.0, sigma_lateral=p0,
                                 final_strain=-0.01, record_every=200, shear=mode)
        curves[mode]["F"] = st.F
    c = curves["strain"]
    assert np.max(np.abs(c["shear_strain"])) < 1e-14
    assert abs(c["F"][0, 1]) < 1e-14 and abs(c["F"][1, 0]) < 1e-14
    assert c["lateral_error_max"] < 0.05                  # the same stated servo tolerance as above
    assert np.max(np.abs(curves["stress"]["sigma_shear"][5:])) < 0.05 * p0
    # the shear-stress servo does strain the cell: the control is not a no-op
    assert np.max(np.abs(curves["stress"]["shear_strain"])) > 1e-6
    with pytest.raises(ValueError, match="shear"):
        run_mixed(packed.copy(), params_elastic, -2.0, p0, -0.01, shear="none")


def test_run_job_bytes_round_trip(packed, params_elastic):
    d = np.array([[-1e-4, 0.0], [0.0, 5e-5]])
    P, snap, info = run_job(encode(packed), d, params_elastic, tangent=True)
    new, res = run_increment(packed, d, params_elastic, tangent=True)
    assert P.tobytes() == res.P.tobytes() and snap == encode(new, compress=False)  # run_job: uncompressed
    assert info["converged"] and np.asarray(info["tangent"]).shape == (2, 2, 2, 2)
    np.testing.assert_allclose(decode(snap).F, np.eye(2) + d, rtol=0, atol=1e-15)
    # a perturbed tangent run keeps no state: same P, no snapshot encoded
    P2, snap2, _ = run_job(encode(packed), d, params_elastic, tangent=True, snapshot_out=False)
    assert P2.tobytes() == P.tobytes() and snap2 == b""


def test_relax_converges_and_fixed_runs_exact_steps(packed, params_elastic):
    d = np.array([[-2e-4, 0.0], [0.0, 0.0]])
    _, r = run_increment(packed, d, params_elastic, mode="relax")
    assert r.converged and r.unbalanced < params_elastic.tol_unbalanced
    pf = dataclasses.replace(params_elastic, fixed_steps=123)
    _, rf = run_increment(packed, d, pf, mode="fixed")
    assert rf.steps == rf.load_steps + 123 == 10 + 123


def test_sieve_sampling_follows_mass_curve():
    rng = np.random.default_rng(5)
    d = sample_diameters(20000, 0.5e-3, 16e-3, None, rng)
    assert d.min() >= 0.5e-3 and d.max() <= 16e-3
    curve = fuller_curve(0.5e-3, 16e-3)
    mass = d ** 2
    for dd, passing in curve[4::6]:
        assert np.sum(mass[d <= dd]) / mass.sum() == pytest.approx(passing, abs=0.06)
    a = sample_diameters(50, 1e-3, 2e-3, None, np.random.default_rng(1))
    b = sample_diameters(50, 1e-3, 2e-3, None, np.random.default_rng(1))
    assert a.tobytes() == b.tobytes()
