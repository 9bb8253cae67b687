"""``femdem reproduce concrete --quick`` end to end (reduced gradings, about 20 s)."""
import json

from femdem_macro.reproduce_concrete import markdown_tables, reproduce_concrete


def test_reproduce_concrete_quick(tmp_path):
    d = reproduce_concrete(quick=True, out_dir=tmp_path / "out", figures_dir=tmp_path / "fig",
                           results_dir=tmp_path / "res")
    assert d["ok"]
    saved = json.loads(open(d["results"]).read())
    assert {"baseline", "grading", "velocity", "sensitivity", "scatter"} <= set(saved)
    assert len(d["figures"]) == 8
    assert "Sensitivity" in markdown_tables(saved)
    b = saved["baseline"]
    assert b["compression"]["peak_stress"] > 10 * b["tension"]["peak_stress"] > 0
