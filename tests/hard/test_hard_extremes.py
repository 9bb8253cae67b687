"""Case 9: extreme but valid materials run or are refused with a reason, never hang or NaN."""
import time

from femdem_macro.hard import extremes
from femdem_macro.hard.extremes import case_extremes

from hard_helpers import assert_checks


def test_extreme_materials_run_or_are_refused():
    res = case_extremes(quick=True)
    assert_checks(res)
    m = res["margins"]
    for name in extremes.VARIANTS:
        if m[name]["status"] == "ran":
            assert m[name]["prep_converged"], name
            assert abs(m[name]["p0_reached_Pa"] - 1e5) < 0.02e5, name  # the scene's tolerance is 1 %
    assert m["size-ratio-1"]["solid_fraction"] > m["friction-0"]["solid_fraction"]  # monodisperse crystallises
    assert m["wall_s"] < 120.0


def test_a_hanging_variant_is_reported_as_timeout(monkeypatch):
    monkeypatch.setattr(extremes, "run_variant", lambda overrides: time.sleep(60))
    t0 = time.perf_counter()
    out = extremes._run_with_timeout({}, 1.0)
    assert out["status"] == "timeout" and "1 s" in out["reason"]
    assert time.perf_counter() - t0 < 10.0
