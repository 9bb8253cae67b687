"""run_stack calls run_increment directly: its StackRun equals what run_job per row gives, bit for bit."""

import dataclasses

import numpy as np
import pytest

from femdem_rve.job import increment_info, run_increment, run_job, run_stack
from femdem_rve.micro import micro_descriptors
from femdem_rve.snapshot import decode, encode


def _no_time(info: dict) -> dict:
    return {k: v for k, v in info.items() if k != "time_s"}  # wall time: the one field that differs


def _stack_by_run_job(snapshot, dF, params, *, mode, tangent, substeps_like, snapshot_out):
    """The former run_stack: run_job for the base run and each perturbed run."""
    base = dF[0]
    like = None if substeps_like is None else np.asarray(substeps_like, dtype=np.float64).reshape(2, 2)
    P, snap, info = run_job(
        snapshot, base, params, mode=mode, tangent=tangent, substeps_like=like, snapshot_out=snapshot_out
    )
    A = info.pop("tangent", None)
    Ps, runs = [P], []
    for d in dF[1:]:
        Pk, _, run_info = run_job(
            snapshot, d, params, mode=mode, substeps_like=base if like is None else like, snapshot_out=False
        )
        Ps.append(Pk)
        runs.append(run_info)
    return np.array(Ps), snap, info, runs, None if A is None else np.asarray(A, dtype=np.float64)


@pytest.mark.parametrize(
    "mode, tangent, substeps_like, snapshot_out",
    [("fixed", True, None, True), ("relax", False, None, "deferred"), ("fixed", True, "given", False)],
)
def test_run_stack_equals_run_job_per_row(packed, params_elastic, mode, tangent, substeps_like, snapshot_out):
    base = np.array([[-1e-4, 2e-5], [0.0, 5e-5]])
    eps = 1e-6
    dF = np.array([base] + [base + eps * np.eye(4)[i].reshape(2, 2) for i in range(4)])
    like = None if substeps_like is None else 1.5 * base
    params = dataclasses.replace(params_elastic, fixed_steps=200) if mode == "fixed" else params_elastic
    blob = encode(packed)
    ref_P, ref_snap, ref_info, ref_runs, ref_A = _stack_by_run_job(
        blob, dF, params, mode=mode, tangent=tangent, substeps_like=like, snapshot_out=snapshot_out
    )
    out = run_stack(blob, dF, params, mode=mode, tangent=tangent, substeps_like=like, snapshot_out=snapshot_out)
    assert out.P.shape == (5, 2, 2) and out.P.dtype == ref_P.dtype and out.P.tobytes() == ref_P.tobytes()
    if snapshot_out == "deferred":
        assert callable(out.snapshot) and out.snapshot() == ref_snap()
    else:
        assert out.snapshot == ref_snap
    # the kept base run's micro descriptors: run_stack's only addition
    micro = out.info.pop("micro", None)
    assert _no_time(out.info) == _no_time(ref_info) and list(out.info) == list(ref_info)
    assert (micro is None) == (not snapshot_out)
    if snapshot_out:
        snap = out.snapshot() if callable(out.snapshot) else out.snapshot
        assert micro == micro_descriptors(decode(snap), params)
    assert "tangent" not in out.info
    assert [_no_time(r) for r in out.runs] == [_no_time(r) for r in ref_runs]
    assert [list(r) for r in out.runs] == [list(r) for r in ref_runs]
    if tangent:
        assert out.tangent.shape == (2, 2, 2, 2) and out.tangent.dtype == ref_A.dtype
        assert out.tangent.tobytes() == ref_A.tobytes() and out.tangent.flags.c_contiguous
    else:
        assert out.tangent is None and ref_A is None
    assert out.dem_s == pytest.approx(out.info["time_s"] + sum(r["time_s"] for r in out.runs), rel=1e-12)


def test_increment_info_is_run_jobs_info(packed, params_elastic):
    d = np.array([[-1e-4, 0.0], [0.0, 5e-5]])
    params = dataclasses.replace(params_elastic, fixed_steps=100)
    _, res = run_increment(packed, d, params, tangent=True)
    _, _, info = run_job(packed, d, params, tangent=True, snapshot_out=False)
    assert _no_time(increment_info(res)) == _no_time(info) and list(increment_info(res)) == list(info)
    assert "tangent" not in increment_info(res, with_tangent=False)
