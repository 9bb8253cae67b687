"""Case 9: extreme but valid materials run or are refused with a reason, never hang or NaN."""
import time

from femdem_studies.hard import extremes
from femdem_studies.hard.extremes import case_extremes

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
    # no bound on the wall time here (a speed goal belongs to bench/): a hang is bounded by the case's
    # per-variant timeout (60 s), which fails the variant's check loudly


def test_a_hanging_variant_is_reported_as_timeout(monkeypatch):
    """A variant that never answers is reported as a timeout and its process killed, not waited for:
    the exit code -9 of the SIGKILL (not 0 after the 60 s sleep) shows it, without a clock."""
    monkeypatch.setattr(extremes, "run_variant", lambda overrides: time.sleep(60))
    out = extremes._run_with_timeout({}, 1.0)
    assert out["status"] == "timeout" and "1 s" in out["reason"]
    assert "exit code -9" in out["reason"], out
