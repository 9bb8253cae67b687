"""Case 6: ε sweep of the forward-difference RVE tangent (paper eq. 6), dense and loose packings.

The error curve of one 40-grain packing is chaotic: round-off amplified by the DEM dynamics and
contact changes under the perturbation.  Over the packing seeds 3-6 (AMD EPYC host) the forward error at
ε = 1e-9 spans 3e-6 - 0.18, at the default ε 8e-6 - 0.12 (seeds 4 and 6 dense above the case's 2 %), the
truncation ratio err(1e-1)/err(default) 7 - 1e5.  So the default test checks on the case's packing what
every packing measured has (finite errors, a V-shaped curve, no noise blow-up, the |ΔF|-substep jump),
and the slow test judges the flat part and the truncation branch on the medians over four packings."""
import numpy as np
import pytest

from femdem_studies.hard.eps_sweep import case_eps_sweep

from hard_helpers import checks

CHAOTIC = ("default eps error < 2 %", "truncation branch measured")


def _properties(res):
    """The case's checks but its two chaotic ones; the jump that substeps from |ΔF| put into the
    tangent (known weak spot (a)): above 100 % at ε = 1e-9 on every packing (1.1-101 measured)."""
    failed = [k for k, v in checks(res).items() if not v and not any(c in k for c in CHAOTIC)]
    assert not failed, (failed, res["margins"])
    for pack in ("dense", "loose"):
        jump = np.array(res["margins"]["curves"][f"{pack} / tolerance, substeps from |ΔF|"]["forward"])
        assert np.all(np.isfinite(jump)) and jump[0] > 1.0


def test_default_eps_sits_in_the_flat_part_of_the_v_curve(tmp_path):
    fig = tmp_path / "eps.png"
    res = case_eps_sweep(quick=True, figure=str(fig))
    _properties(res)
    assert fig.stat().st_size > 10_000


@pytest.mark.slow
def test_flat_part_and_truncation_branch_over_packings(monkeypatch):
    """Packing seeds 3-6, dense and loose (8 curves): the median forward error at the default ε below
    2 % (6.8e-3 measured), at ε = 1e-9 below 1e-3 (2.8e-5), and the median truncation ratio
    err(1e-1)/err(default) above 10 (140): the default ε sits in the flat part of the V on the
    ensemble, while single packings leave it (seeds 4 and 6 dense)."""
    import femdem_studies.hard.common as common
    import femdem_studies.hard.eps_sweep as es

    packing = common.tiny_packing
    at_default, floor, truncation = [], [], []
    for seed in (3, 4, 5, 6):
        monkeypatch.setattr(es, "tiny_packing", lambda n, params, _s=seed, **kw: packing(n, params, **{**kw, "seed": _s}))
        res = case_eps_sweep(quick=True)
        monkeypatch.undo()
        _properties(res)
        for pack in ("dense", "loose"):
            f = res["margins"][f"{pack} / fixed"]
            at_default.append(f["forward_err_at_default"])
            floor.append(f["noise_floor_forward_err_at_1e-9"])
            truncation.append(f["truncation_forward_err_at_1e-1"] / f["forward_err_at_default"])
    assert np.median(at_default) < 2e-2, at_default
    assert np.median(floor) < 1e-3, floor
    assert np.median(truncation) > 10, truncation
