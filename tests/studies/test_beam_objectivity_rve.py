"""Mesh objectivity with RVEs (issue 25 point 4; femdem_studies.beam.objectivity_rve).

The scenes: band elements of 1.5 and 3 mm under the coupled volume get RVE cells of 0.75 and 1.5 mm
(h/2, 2x2 Q4 points), the local control keeps 0.75 mm on the 3 mm mesh; both meshes fit the study's
6 mm notch and not the paper's 3 mm one at h = 3 mm (the reason the study widens it).

The record (``bench/results/beam-objectivity-rve-2026-12-25.json``; its runs took 42, 58 and 19 min with
two to four at a time on 2 cores, see the study's docstring for the commands) is checked as written: each run's
scene is the study's, its work and dissipation recomputed from its curve (numpy's trapezoid), the
comparison recomputed by hand to the CMOD where the shorter run of a pair stopped, and the issue's
criteria (peak within 5 %, D within 10 %) from those numbers.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from femdem_macro.scene_problem import build_mesh, coupled_volume_scene
from femdem_protocol.scene import parse_scene
from femdem_studies.beam.objectivity import CRITERIA, compare
from femdem_studies.beam.objectivity_rve import LOCAL_CELL, NOTCH_WIDTH, scene_for

ROOT = Path(__file__).resolve().parents[2]
RECORD = ROOT / "bench" / "results" / "beam-objectivity-rve-2026-12-25.json"


def _cell(d: dict) -> float:
    scene = parse_scene(d, "beam scene")
    return float(coupled_volume_scene(scene, build_mesh(scene)).material.cell_size)


def test_the_study_scenes_couple_the_cell_to_the_mesh():
    for h in (0.003, 0.0015):
        d = scene_for(h)
        assert d["macro"]["mesh"]["h"] == h and d["macro"]["mesh"]["notch_width"] == NOTCH_WIDTH
        assert _cell(d) == pytest.approx(h / 2, rel=1e-12)  # √(w det J) of a 2x2 point of an h x h element
    local = scene_for(0.003, "local")
    assert "regularization" not in local["macro"]["material"] and _cell(local) == LOCAL_CELL
    with pytest.raises(ValueError, match="rule"):
        scene_for(0.003, "crack-band")


def test_the_paper_notch_admits_no_3mm_band_element():
    """Why the study widens the notch: at the paper's 3 mm notch the scene refuses h = 3 mm by name."""
    from femdem_studies.reproduce.beam import beam_scene

    d = beam_scene(False, {"macro.mesh.h": 0.003})
    with pytest.raises(ValueError, match="notch's half-width"):
        build_mesh(parse_scene(d, "beam scene"))


@pytest.fixture(scope="module")
def record() -> dict:
    if not RECORD.exists():
        pytest.skip(f"no {RECORD.name} in bench/results")
    return json.loads(RECORD.read_text())


def test_the_recorded_numbers_follow_from_the_recorded_curves(record):
    assert record["criteria"] == CRITERIA == {"peak": 0.05, "dissipated": 0.10}
    assert record["notch_width_m"] == NOTCH_WIDTH
    for r in record["runs"]:
        # the run is the study's scene (the local control's fine mesh is the coupled-volume run of it)
        assert r["scene"] == scene_for(r["h"], "coupled-volume" if r.get("same_run_as") else r["rule"])
        c = r["curve"]
        P, d, cmod, psi = (np.asarray(c[k]) for k in ("load", "deflection", "cmod", "stored_energy"))
        assert P[0] == d[0] == cmod[0] == psi[0] == 0.0 and np.all(np.diff(cmod) > 0) and np.all(psi >= 0)
        W = float(np.trapezoid(P, d))  # numpy's, not the study's sum
        assert W == pytest.approx(r["work_J"], rel=1e-12)
        assert W - psi[-1] == pytest.approx(r["dissipated_J"], rel=1e-12)
        assert P.max() == r["peak"]["load_N"]
        if r["stop"]["reason"].startswith("load below"):  # the study's stop rule, not a run ended by hand
            assert r["last"]["load_over_peak"] < 0.3
    assert compare(record["runs"]) == record["comparison"]


def test_the_recorded_comparison_by_hand(record):
    """Each pair to the CMOD where its shorter run stopped: W by numpy's trapezoid on the points up to it
    plus the partial segment (P and δ linear in CMOD on it), Ψ interpolated linearly."""

    def upto(r, end):
        c = r["curve"]
        P, d, cmod, psi = (np.asarray(c[k]) for k in ("load", "deflection", "cmod", "stored_energy"))
        n = int(np.sum(cmod <= end))
        P_end, d_end = np.interp(end, cmod, P), np.interp(end, cmod, d)
        W = float(np.trapezoid(np.append(P[:n], P_end), np.append(d[:n], d_end)))
        return P[:n].max(), W - float(np.interp(end, cmod, psi))

    runs = {(r["rule"], r["h"]): r for r in record["runs"]}
    assert {c["rule"] for c in record["comparison"]} >= {"coupled-volume"}
    for c in record["comparison"]:
        coarse, fine = runs[(c["rule"], c["h_coarse"])], runs[(c["rule"], c["h_fine"])]
        assert coarse["cell_m"] == (2 * fine["cell_m"] if c["rule"] == "coupled-volume" else fine["cell_m"])
        end = min(coarse["to_cmod_m"], fine["to_cmod_m"])
        assert c["to_cmod_m"] == end
        (pc, Dc), (pf, Df) = upto(coarse, end), upto(fine, end)
        dp, dD = pf / pc - 1, Df / Dc - 1
        assert (dp, dD) == pytest.approx((c["peak_rel_diff"], c["dissipated_rel_diff"]), rel=1e-9)
        assert c["peak_within_5pc"] == (abs(dp) <= 0.05) and c["dissipated_within_10pc"] == (abs(dD) <= 0.10)


def test_the_recorded_ensembles_follow_from_their_members(record):
    """The peak per packing seed of each mesh (seed 1: the study's runs) and the cells' tension per
    seed: means, standard deviations (ddof 1) and the ratio of the meshes' means recomputed."""
    ens = record.get("peak_ensemble")
    if ens is None:
        pytest.skip("the record has no peak ensemble")
    main = {r["h"]: max(r["curve"]["load"]) for r in record["runs"] if r["rule"] == "coupled-volume"}
    for m in ens["meshes"]:
        peaks = np.array([r["peak_N"] for r in m["per_seed"]])
        assert [r["seed"] for r in m["per_seed"]] == ens["seeds"] and m["cell_m"] == m["h"] / 2
        assert m["mean"] == pytest.approx(peaks.mean(), rel=1e-12)
        assert m["std"] == pytest.approx(peaks.std(ddof=1), rel=1e-12)
        assert m["per_seed"][0]["peak_N"] == main[m["h"]]  # seed 1 is the study's run
        assert all(r.get("past_peak", True) for r in m["per_seed"])  # each stopped past its peak
    coarse, fine = ens["meshes"][0], ens["meshes"][-1]
    assert coarse["h"] > fine["h"]
    assert ens["mean_peak_rel_diff"] == pytest.approx(fine["mean"] / coarse["mean"] - 1, rel=1e-12)
    assert ens["within_5pc"] == (abs(ens["mean_peak_rel_diff"]) <= 0.05)
    n_c, n_f = len(coarse["per_seed"]), len(fine["per_seed"])
    rel = np.hypot(fine["std"] / fine["mean"] / np.sqrt(n_f), coarse["std"] / coarse["mean"] / np.sqrt(n_c))
    se = (1 + ens["mean_peak_rel_diff"]) * rel
    assert ens["standard_error"] == pytest.approx(se, rel=1e-12)
    lo, hi = ens["interval_95"]
    assert (lo, hi) == pytest.approx((ens["mean_peak_rel_diff"] - 1.96 * se, ens["mean_peak_rel_diff"] + 1.96 * se))
    assert ens["interval_within_5pc"] == (max(-lo, hi) <= 0.05)
    for row in record.get("cell_tension_ensemble", []):
        for k in ("E_Pa", "f_t_Pa", "strain_at_peak"):
            v = np.array([r[k] for r in row["per_seed"]])
            assert row["stats"][k]["mean"] == pytest.approx(v.mean(), rel=1e-12)
            assert row["stats"][k]["std"] == pytest.approx(v.std(ddof=1), rel=1e-12)


def test_the_recorded_correlations_of_peak_and_cell(record):
    """The beam's peak against its cell's f_t and E across seeds, recomputed by hand (Pearson)."""
    if "peak_vs_cell" not in record:
        pytest.skip("the record has no peak-to-cell correlation")
    cells = {t["cell_m"]: {r["seed"]: r for r in t["per_seed"]} for t in record["cell_tension_ensemble"]}
    meshes = {m["h"]: m for m in record["peak_ensemble"]["meshes"]}
    for c in record["peak_vs_cell"]:
        peaks = {r["seed"]: r["peak_N"] for r in meshes[c["h"]]["per_seed"]}
        P = np.array([peaks[s] for s in c["seeds"]])
        for key, field in (("r_peak_f_t", "f_t_Pa"), ("r_peak_E", "E_Pa")):
            x = np.array([cells[c["cell_m"]][s][field] for s in c["seeds"]])
            dx, dP = x - x.mean(), P - P.mean()
            assert c[key] == pytest.approx(float(dx @ dP / np.sqrt((dx @ dx) * (dP @ dP))), rel=1e-9)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--case", "x"], "--case: H_MM:RULE"),
        (["--case", "3:crack-band"], "rule: 'coupled-volume' or 'local'"),
        (["--case", "2:local"], "notch's half-width"),  # 2 mm does not divide the 3 mm half-width
        (["--case", "1:coupled-volume"], "below 2.2 d_max"),  # a 0.5 mm cell of 0.3 mm grains
        (["--peak-seeds", "1,x"], "--peak-seeds: comma-separated"),
        (["--peak-seeds", "0,1"], "seeds >= 1"),
        (["--seeds", "-1"], "--seeds: a whole number >= 0"),
    ],
)
def test_the_cli_refuses_bad_input_by_name_before_any_run(tmp_path, capsys, args, message):
    from femdem_studies.beam.objectivity_rve import main

    with pytest.raises(SystemExit) as ex:
        main([*args, "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out")])
    assert ex.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "out").exists()  # nothing half-written
