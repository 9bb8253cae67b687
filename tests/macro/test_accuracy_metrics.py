"""Accuracy study numerics: curve errors against closed forms, the Pareto front against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest

from femdem_studies.accuracy import curve_errors, curve_features, dilatancy_angle_deg, l2_relative, pareto_front
from femdem_studies.accuracy.pareto import dominates


def _curve(e, q, v):
    return {"axial_strain": list(e), "deviatoric_stress": list(q), "volumetric_strain": list(v)}


def test_l2_of_a_shifted_line_is_the_closed_form() -> None:
    # q_ref = k ε on [0, 1], q = k ε + c: sqrt(∫c² dε / ∫k²ε² dε) = c √3 / k
    k, c = 2.0e5, 1.5e3
    e_ref = np.linspace(0.0, 1.0, 11)       # coarse reference: linear interpolation is exact
    e = np.linspace(0.0, 1.3, 57)           # longer, finer curve: compared over [0, 1] only
    got = l2_relative(e_ref, k * e_ref, e, k * e + c, n=2001)
    assert got == pytest.approx(c * math.sqrt(3.0) / k, rel=1e-6)


def test_l2_is_zero_for_the_same_curve_and_nan_without_overlap() -> None:
    e = np.linspace(0, 0.02, 30)
    q = 1e5 * np.sin(60 * e)
    assert l2_relative(e, q, e, q) == 0.0
    assert math.isnan(l2_relative(e, q, e + 1.0, q))


def test_dilatancy_angle_of_a_straight_post_peak_branch() -> None:
    # after the peak at ε1 = 0.01, ε_v falls with slope −s: sin ψ = −dε_v/dγ, γ = ε1 − ε3, ε3 = ε_v − ε1
    s, e_pk = 0.6, 0.01
    e = np.linspace(0.0, 0.05, 101)
    q = np.where(e <= e_pk, 1e7 * e, 1e5 - 1e5 * (e - e_pk))
    v = np.where(e <= e_pk, 0.2 * e, 0.2 * e_pk - s * (e - e_pk))
    post = e >= e_pk
    gamma = e - (v - e)
    direct = -np.diff(v[post]) / np.diff(gamma[post])          # independent: finite differences
    psi = dilatancy_angle_deg(_curve(e, q, v))
    assert psi == pytest.approx(math.degrees(math.asin(direct.mean())), abs=1e-9)
    assert psi == pytest.approx(math.degrees(math.asin(s / (2 + s))), abs=1e-9)
    f = curve_features(_curve(e, q, v))
    assert f["peak_q"] == pytest.approx(1e5) and f["strain_at_peak"] == pytest.approx(e_pk)


def test_a_curve_that_stops_at_its_peak_has_no_dilatancy_angle() -> None:
    e = np.linspace(0, 0.01, 20)
    assert dilatancy_angle_deg(_curve(e, 1e7 * e, 0.1 * e)) is None


def test_curve_errors_of_a_scaled_curve() -> None:
    e = np.linspace(0, 0.04, 81)
    q = 1e5 * np.sin(np.pi * e / 0.04 * 0.8)
    v = 0.1 * e
    err = curve_errors(_curve(e, q, v), _curve(e, 1.03 * q, v))
    assert err["peak_q_rel"] == pytest.approx(0.03, rel=1e-9)
    assert err["l2_rel"] == pytest.approx(0.03, rel=1e-6)      # |1.03 q − q| / |q| for every ε
    assert err["strain_at_peak_abs"] == 0.0
    assert curve_errors(_curve(e, q, v), _curve(e, q, v))["l2_rel"] == 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pareto_front_is_the_non_dominated_set(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = rng.lognormal(size=60).round(1)      # rounding makes ties in cost
    err = rng.lognormal(size=60).round(1)
    err[5] = np.nan
    front = pareto_front(cost.tolist(), err.tolist())
    pts = list(zip(cost, err))
    brute = {i for i, p in enumerate(pts) if np.isfinite(p[1])
             and not any(dominates(q, p) for j, q in enumerate(pts) if j != i and np.isfinite(q[1]))}
    # of exact duplicates the front keeps one
    assert {pts[i] for i in front} == {pts[i] for i in brute}
    assert len(front) == len({pts[i] for i in front})
    assert all(cost[a] < cost[b] and err[a] > err[b] for a, b in zip(front, front[1:]))


def test_pareto_front_refuses_unequal_lengths() -> None:
    with pytest.raises(ValueError, match="length"):
        pareto_front([1.0, 2.0], [1.0])


def test_prepeak_l2_sees_only_the_branch_before_the_reference_peak() -> None:
    # q = e up to the peak at 2 %, then falling; the other curve equals it before the peak and is
    # 1.5 x the reference after: the whole-curve error is positive, the before-peak error zero;
    # scaled by 1.05 everywhere, the before-peak error is 5 % (closed form of a scaled curve)
    e = np.linspace(0.0, 0.05, 501)
    q = np.where(e <= 0.02, e, 0.02 - 0.5 * (e - 0.02))
    ref = {"axial_strain": e.tolist(), "deviatoric_stress": q.tolist(), "volumetric_strain": (0 * e).tolist()}
    after = np.where(e <= 0.02, q, 1.5 * q)
    other = dict(ref, deviatoric_stress=after.tolist())
    err = curve_errors(ref, other)
    assert err["l2_rel"] > 0.1
    assert err["l2_rel_prepeak"] == pytest.approx(0.0, abs=1e-12)
    scaled = dict(ref, deviatoric_stress=(1.05 * q).tolist())
    assert curve_errors(ref, scaled)["l2_rel_prepeak"] == pytest.approx(0.05, rel=1e-9)
