"""bench/concrete_slow_velocity.py: the slow runs merge into the study's velocity table, a run of the
same velocity replacing the study's row, and the strength-velocity figure is written."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _module():
    spec = importlib.util.spec_from_file_location("concrete_slow_velocity", ROOT / "bench" / "concrete_slow_velocity.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _case(mode, v, peak):
    return {"mode": mode, "velocity": v, "peak_stress": peak, "strain_at_peak": 1e-3, "steps": int(1 / v)}


def test_figure_merges_study_and_slow_runs(tmp_path, capsys):
    mod = _module()
    study = {"velocity": {"compression": [_case("compression", 0.25, 13e6), _case("compression", 0.025, 14e6)],
                          "tension": [_case("tension", 0.025, 1.4e6)]}}
    (tmp_path / "concrete-2026-01-01.json").write_text(json.dumps(study))
    (tmp_path / "concrete-velocity-compression-0.0025mms.json").write_text(
        json.dumps({"case": _case("compression", 2.5e-6, 14.5e6)}))
    (tmp_path / "concrete-velocity-tension-25mms.json").write_text(  # same velocity as a study row: replaces it
        json.dumps({"case": _case("tension", 0.025, 1.3e6)}))
    out = mod.figure(out=tmp_path / "fig.png", results=tmp_path)
    assert out.exists() and out.stat().st_size > 1000
    lines = [ln.split() for ln in capsys.readouterr().out.splitlines()]
    table = {(ln[0], float(ln[1])): float(ln[3]) for ln in lines}
    assert table == {("compression", 0.0025): 14.5, ("compression", 25.0): 14.0, ("compression", 250.0): 13.0,
                     ("tension", 25.0): 1.3}


def test_bad_input_names_the_field():
    import pytest

    mod = _module()
    with pytest.raises(ValueError, match="mode"):
        mod.run("shear", 1e-3)
    with pytest.raises(ValueError, match="velocity"):
        mod.run("tension", -1.0)
