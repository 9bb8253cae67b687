"""Case 3: unloading and reloading mid-test at the DEM element level (shear cycles on one RVE).

The modulus ratio of one 60-grain packing is chaotic (packing seeds 3-7: 2.24, 2.85, 1.90, 1.51, 2.41,
AMD EPYC host): the case runs on the packing seeds 3-7 and its ratio is judged on their mean."""
import numpy as np

from femdem_studies.hard.unloading import case_unloading

from hard_helpers import checks

SEEDS = (3, 4, 5, 6, 7)
K = 4.0
REF_RATIO = (2.18, 0.51)   # unloading / loading modulus, mean +- sample std over the packing seeds 3-7
CHAOTIC = ("unloading_stiffer_than_loading (1.5x)",)


def _case(seed, monkeypatch):
    import femdem_studies.hard.common as common
    import femdem_studies.hard.unloading as un

    packing = common.tiny_packing
    monkeypatch.setattr(un, "tiny_packing", lambda n, params, **kw: packing(n, params, **{**kw, "seed": seed}))
    try:
        return case_unloading(quick=True)
    finally:
        monkeypatch.undo()


def test_unloading_is_stiffer_and_cycles_shake_down(monkeypatch):
    """Every packing: the case's checks but its 1.5x margin (no NaN, relaxations converged, shakedown,
    loading resumes above the cycle top and softer than unloading), unloading stiffer than loading
    (ratio > 1: elastic unloading against the frictional loading), ratcheting per cycle below 2 % of
    the cycle's range (0.27-0.41 % measured).  The mean ratio over the seeds at least 1.27, the band
    reference mean - K std / sqrt(5), K = 4 (the old check, > 1.5 for one packing: seed 6 gives 1.508)."""
    ratios = []
    for seed in SEEDS:
        res = _case(seed, monkeypatch)
        failed = [k for k, v in checks(res).items() if not v and k not in CHAOTIC]
        assert not failed, (seed, failed, res["margins"])
        m = res["margins"]
        assert m["ratio"] > 1.0
        assert m["top_drifts_Pa"][-1] < 0.02 * m["cycle_range_Pa"]
        ratios.append(m["ratio"])
    assert np.mean(ratios) >= REF_RATIO[0] - K * REF_RATIO[1] / np.sqrt(len(SEEDS)) > 1.0, ratios
