"""Case 8: the time step (1e5 DEM steps per variant on 40 discs) and the refusal above dt_crit."""
import pytest

from femdem_studies.hard.timestep import case_timestep

from criteria import KNOWN_UNSTABLE
from hard_helpers import assert_checks, checks


@pytest.fixture(scope="module")
def timestep_case():
    return case_timestep(quick=True)


def test_stable_time_steps_keep_energy_bounded_and_overlimit_steps_are_refused(timestep_case):
    assert_checks(timestep_case)
    v = timestep_case["margins"]["variants"]
    assert v["viscous-0.5 (scene default)"]["E_end_over_E0"] < 1.0  # damped: the kick is dissipated
    assert v["undamped-ks0-0.3"]["E_max_over_E0"] < 1.05  # conservative central springs at 0.3 dt_crit
    assert all(r["steps"] == 100_000 for r in v.values())


def test_point_nine_of_dt_crit_is_stable_on_a_dense_packing(timestep_case):
    v = timestep_case["margins"]["variants"]
    for name in ("viscous-0.9", "undamped-ks0.5-0.9", "undamped-ks0-0.9"):
        assert checks(timestep_case)[f"stable: {name}"] and v[name]["dt_over_dt_crit"] == pytest.approx(0.9), (name, v[name])
    assert not KNOWN_UNSTABLE
