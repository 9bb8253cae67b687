"""Batches of DEM steps (the cancel checks of issue 20, item 4) and buffer regrowth do not change
a result: a run cut into batches, or resumed after contact-buffer overflows, is bitwise the run of
one kernel call; ``should_stop`` is asked once per batch and stops the run when it says so."""

from __future__ import annotations

import numpy as np
import pytest

import femdem_rve.engine as engine
from femdem_rve.engine import StepsCancelled, run_steps
from femdem_rve.job import run_increment

FIELDS = ("s", "u", "omega", "f", "torque", "fs", "fn", "sigma", "h", "pi", "pj", "img")


def _same(a, b) -> None:
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and np.array_equal(x, y), name
    assert a.step == b.step


@pytest.mark.parametrize("mode", ["relax", "fixed"])
def test_batched_run_is_bitwise_one_call(packed, params_elastic, monkeypatch, mode) -> None:
    dF = np.array([[-2e-3, 5e-4], [0.0, 1e-3]])
    one, res_one = run_increment(packed, dF, params_elastic, mode=mode)
    monkeypatch.setattr(engine, "BATCH_DISC_STEPS", 64 * packed.n)  # a batch of 64 steps
    calls = []
    batched, res_b = run_increment(packed, dF, params_elastic, mode=mode,
                                   should_stop=lambda: calls.append(1) is not None)
    _same(one, batched)
    assert res_one.steps == res_b.steps and np.array_equal(res_one.P, res_b.P)
    assert len(calls) == (res_b.steps - 1) // 64  # asked between batches, not after the last


def test_regrowth_resume_is_bitwise_one_call(packed, params_elastic) -> None:
    from femdem_rve.cell import polar_path

    F = packed.F
    h_path = polar_path(F, F + np.diag([-0.03, -0.01]), packed.h0, 600)  # new contacts form
    a = packed.copy()
    b = packed.copy()
    out_a = run_steps(a, params_elastic, n_total=1600, stop_mode=1, h_path=h_path)
    out_b = run_steps(b, params_elastic, n_total=1600, stop_mode=1, h_path=h_path, capacity=b.m)  # full at once
    assert out_b["regrowths"] >= 1 and out_a["regrowths"] == 0
    _same(a, b)
    assert out_a["steps"] == out_b["steps"] and out_a["converged"] == out_b["converged"]


def test_should_stop_stops_between_batches(packed, params_elastic, monkeypatch) -> None:
    monkeypatch.setattr(engine, "BATCH_DISC_STEPS", 100 * packed.n)
    answers = iter([False, False, True])
    st = packed.copy()
    with pytest.raises(StepsCancelled, match="stopped after 300 of 100000 DEM steps"):
        run_steps(st, params_elastic, n_total=100_000, should_stop=lambda: next(answers))
