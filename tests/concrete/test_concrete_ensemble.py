"""Statistics of the seed ensembles (``femdem_studies.concrete.ensemble``) against closed forms and an
independent numpy computation; the runs themselves are covered by ``femdem reproduce concrete --quick``
(test_reproduce_quick.py)."""
import math

import numpy as np
import pytest

from femdem_studies.concrete.ensemble import ratio_of_means, sample_summary


def test_sample_summary_closed_form():
    s = sample_summary([1.0, 2.0, 3.0, 4.0])
    assert s["n"] == 4 and s["mean"] == 2.5 and s["min"] == 1.0 and s["max"] == 4.0
    assert s["std"] == pytest.approx(math.sqrt(5.0 / 3.0), rel=1e-15)
    assert s["sem"] == pytest.approx(math.sqrt(5.0 / 3.0) / 2.0, rel=1e-15)
    one = sample_summary([7.5])
    assert one["mean"] == 7.5 and one["std"] == 0.0 and one["sem"] == 0.0
    with pytest.raises(ValueError, match="values"):
        sample_summary([])


def test_ratio_of_means_against_numpy_and_monte_carlo():
    rng = np.random.default_rng(3)
    a, b = rng.normal(1.3e6, 0.1e6, 12), rng.normal(15e6, 1.5e6, 9)
    r = ratio_of_means(a, b)
    ref = a.mean() / b.mean()
    ref_sem = ref * math.hypot(a.std(ddof=1) / math.sqrt(12) / a.mean(), b.std(ddof=1) / math.sqrt(9) / b.mean())
    assert r["value"] == pytest.approx(ref, rel=1e-13)
    assert r["sem"] == pytest.approx(ref_sem, rel=1e-12)
    assert r["per_seed"] == pytest.approx(list(a[:9] / b), rel=1e-15)   # pairs up to the shorter sample
    # the delta method's standard error is the spread of the ratio of means over repeated experiments
    # (relative errors of a few %: the linearisation holds to about 1 %; Monte Carlo 4000 repeats: 3 %)
    draws = [rng.normal(1.3e6, 0.1e6, 12).mean() / rng.normal(15e6, 1.5e6, 9).mean() for _ in range(4000)]
    exact = (1.3 / 15) * math.hypot(0.1 / 1.3 / math.sqrt(12), 1.5 / 15 / math.sqrt(9))
    assert np.std(draws) == pytest.approx(exact, rel=0.05)
    # no scatter, no error
    c = ratio_of_means([2.0, 2.0], [8.0, 8.0, 8.0])
    assert c["value"] == 0.25 and c["sem"] == 0.0
    with pytest.raises(ValueError, match="den"):
        ratio_of_means([1.0], [0.0, 0.0])


def test_parse_seeds():
    from femdem_studies.concrete.ensemble import parse_seeds

    assert parse_seeds("1-8") == list(range(1, 9))
    assert parse_seeds("1-3,7") == [1, 2, 3, 7]
    assert parse_seeds("5") == [5]
    for bad in ("", "a", "3-1", "-2", "1,,2"):
        with pytest.raises(ValueError, match="seeds:"):
            parse_seeds(bad)


@pytest.mark.parametrize("args, field", [(["--velocity", "0"], "velocity:"), (["--velocity", "nan"], "velocity:"),
                                         (["--d-min", "0.02"], "d-min:"), (["--d-min", "x"], "d-min:"),
                                         (["--seeds", "4-2"], "seeds:")])
def test_cli_bad_input_names_the_field(tmp_path, capsys, args, field):
    from femdem_studies.concrete.ensemble import main

    out = tmp_path / "ens.json"
    with pytest.raises(SystemExit) as exc:
        main(["--out", str(out), *args])
    assert exc.value.code == 2 and field in capsys.readouterr().err
    assert not out.exists()


def test_cli_runs_the_ensemble_and_records_it(tmp_path, capsys):
    """Two seeds of the coarse grading at 25 mm/s: the file holds the same peaks as independent
    single runs of the same cases (the runs are deterministic bitwise), its inputs and versions."""
    import json

    from femdem_studies.concrete.ensemble import main
    from femdem_studies.concrete.cases import COMP, TENS, uniaxial_case

    out = tmp_path / "ens.json"
    assert main(["--d-min", "4e-3", "--seeds", "2,3", "--velocity", "0.025", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["seeds"] == [2, 3] and doc["velocity"] == 0.025 and "floating_point" in doc["versions"]
    assert "--seeds 2,3" in doc["command"]
    row = doc["rows"][0]
    assert row["d_min"] == 4e-3
    assert row["compression"]["bond_coordination"]["n"] == 2 and 3 < row["compression"]["bond_coordination"]["mean"] < 6
    assert 0.8 < row["tension"]["area_fraction"]["min"] <= row["tension"]["area_fraction"]["max"] < 0.95
    assert row["tension"]["peaks"][1] == uniaxial_case("tension", 4e-3, velocity=0.025, seed=3, **TENS)["peak_stress"]
    assert row["compression"]["peaks"][0] == uniaxial_case("compression", 4e-3, velocity=0.025, seed=2, **COMP)["peak_stress"]
    printed = capsys.readouterr().out
    assert "Seed ensemble" in printed and f"wrote {out}" in printed
