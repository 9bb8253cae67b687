"""Test-only poison job kind (loaded via FEMDEM_WORKER_EXTRA_KINDS): ``dem`` whose RVE of Gauss point
3 returns a NaN stress, as a corrupted or exploding RVE would; every other job is the real ``dem``."""
import numpy as np

from femdem_rve.worker import kinds as _k

POISON_GP = 3


def poisoned_dem(job, ctx):
    if job.gp != POISON_GP:
        return _k.run_dem(job, ctx)
    run_job, params_from_dict = _k._dem_api()

    def nan_job(*args, **kw):
        P, snap, info = run_job(*args, **kw)
        return np.full((2, 2), np.nan), snap, info

    real = _k._dem_api
    _k._dem_api = lambda: (nan_job, params_from_dict)
    try:
        return _k.run_dem(job, ctx)  # the real finiteness check of the production kind fails the job
    finally:
        _k._dem_api = real


KINDS = {"dem": poisoned_dem}
