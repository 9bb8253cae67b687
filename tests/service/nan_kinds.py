"""Test-only poison job kind (loaded via FEMDEM_WORKER_EXTRA_KINDS): ``dem`` whose RVE of Gauss point
3 returns a NaN stress, as a corrupted or exploding RVE would; every other job is the real ``dem``."""
import numpy as np

from femdem_rve.worker import kinds as _k

POISON_GP = 3


def poisoned_dem(job, ctx):
    if job.gp != POISON_GP:
        return _k.run_dem(job, ctx)
    real = _k.run_stack

    def nan_stack(*args, **kw):
        out = real(*args, **kw)
        out.P = np.full_like(out.P, np.nan)
        return out

    _k.run_stack = nan_stack
    try:
        return _k.run_dem(job, ctx)  # the real finiteness check of the production kind fails the job
    finally:
        _k.run_stack = real


KINDS = {"dem": poisoned_dem}
