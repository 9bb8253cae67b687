"""Case 6: ε sweep of the forward-difference RVE tangent (paper eq. 6), dense and loose packings."""
import numpy as np

from femdem_macro.hard.eps_sweep import case_eps_sweep

from hard_helpers import assert_checks


def test_default_eps_sits_in_the_flat_part_of_the_v_curve(tmp_path):
    fig = tmp_path / "eps.png"
    res = case_eps_sweep(quick=True, figure=str(fig))
    assert_checks(res)
    assert fig.stat().st_size > 10_000
    m = res["margins"]
    for pack in ("dense", "loose"):
        f = m[f"{pack} / fixed"]
        # round-off branch: err ~ u |P| / (eps |A|), u = 1.1e-16, amplified by the chaotic DEM
        # dynamics; at 1e-9 it stays below 1e-3 (40 grains; measured 1.2e-5 dense, 3.5e-4 loose)
        assert 1e-8 < f["noise_floor_forward_err_at_1e-9"] < 1e-3
        assert f["forward_err_at_default"] < 1e-2
        # truncation branch: err ~ eps; from 2e-5 to 1e-1 it grows by more than two decades
        assert f["truncation_forward_err_at_1e-1"] > 100 * f["forward_err_at_default"]
        # known weak spot (a): substeps derived from |ΔF| put a jump / eps into the tangent, which
        # dominates below eps ~ 1e-6 (at the default eps it is of the order of the truncation error)
        jump = np.array(m["curves"][f"{pack} / tolerance, substeps from |ΔF|"]["forward"])
        assert jump[0] > 1.0 and jump[0] > 1e4 * f["noise_floor_forward_err_at_1e-9"]
