"""Micro descriptors per Gauss point end to end: a tiny two-scale run writes them in results.json, the
Gauss-point VTU and the REST fields (JSON and CSV), with one sign convention per quantity."""
from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import meshio
import numpy as np
import pytest

from femdem_macro.api.run_views import gauss_fields, gauss_fields_csv, read_steps
from femdem_macro.materials.mirror_pair import _merge_gauss_fields, mirror_F
from femdem_macro.runner import execute
from femdem_protocol.conventions import RESULT_CONVENTIONS
from femdem_protocol.micro import MICRO_FIELDS, fabric_anisotropy

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from femdem_studies.reproduce.biaxial import scene_variant

    scene = scene_variant(ROOT / "scenes" / "demo-two-scale.toml",
                          {"material.n_grains": 40, "macro.displacements.2.uy": -0.0004,
                           "solver.macro.initial_increment": 0.5, "solver.macro.max_increment": 0.5,
                           "output.figures": False})
    out = tmp_path_factory.mktemp("micro")
    assert execute(scene, out, workers=0)["completed"]
    return out


def test_results_json_carries_micro_fields(run_dir):
    doc = json.loads((run_dir / "results.json").read_text())
    n_gp = len(doc["mesh"]["gauss_points"])
    assert n_gp == 16
    for rec in doc["steps"]:
        g = rec["gauss"]
        for name, (shape, _, _) in MICRO_FIELDS.items():
            a = np.asarray(g["micro_" + name], dtype=float)
            assert a.shape == (n_gp, *shape), name
            assert f"gauss.micro_{name}" in doc["conventions"]
        phi = np.asarray(g["micro_fabric"])
        np.testing.assert_allclose(np.trace(phi, axis1=1, axis2=2), 1.0, rtol=1e-12)
        np.testing.assert_allclose(phi, phi.transpose(0, 2, 1), atol=1e-15)
        np.testing.assert_allclose(g["micro_fabric_anisotropy"], fabric_anisotropy(phi), rtol=1e-12)
        sf = np.asarray(g["micro_solid_fraction"])
        assert np.all((0.7 < sf) & (sf < 0.95))  # a dense 2D disc packing under 100 kPa
        z = np.asarray(g["micro_coordination"])
        assert np.all(z > 3.0) and np.all(z <= 6.0)  # loaded, frictional: between isostatic (3) and 6
        assert np.all(np.asarray(g["micro_coordination_all"]) <= z)
        s = np.asarray(g["micro_sliding_fraction"])
        assert np.all((0.0 <= s) & (s < 1.0))
        assert g["micro_broken_bonds"] == [0] * n_gp  # cohesionless
    assert doc["conventions"]["curve.volumetric_strain"]["sign"] == "contraction > 0"


def test_gauss_vtu_carries_micro_fields_and_signed_volumetric_strain(run_dir):
    doc = json.loads((run_dir / "results.json").read_text())
    last = doc["steps"][-1]
    m = meshio.read(run_dir / "paraview" / f"gauss-{last['step']:05d}.vtu")
    n_gp = len(m.points)
    assert "volumetric_strain" not in m.point_data
    F = m.point_data["F"].reshape(n_gp, 3, 3)[:, :2, :2]
    ev = m.point_data["volumetric_strain_contraction_positive"]
    np.testing.assert_allclose(ev, 1.0 - np.linalg.det(F), rtol=1e-12, atol=1e-15)
    assert np.all(ev > 0)  # the specimen is compressed under a confining pressure
    np.testing.assert_allclose(m.point_data["micro_coordination"], last["gauss"]["micro_coordination"], rtol=1e-15)
    fab = m.point_data["micro_fabric"].reshape(n_gp, 3, 3)
    np.testing.assert_allclose(fab[:, :2, :2], last["gauss"]["micro_fabric"], rtol=1e-15)
    assert np.all(fab[:, 2, 2] == 0.0)


def test_rest_fields_and_csv_carry_micro_fields(run_dir):
    doc = json.loads((run_dir / "results.json").read_text())
    step = doc["steps"][-1]["step"]
    records = read_steps(run_dir)
    fields = gauss_fields(records, step)
    assert len(fields["micro_fabric"]) == 16 and len(fields["micro_fabric"][0]) == 2
    rows = list(csv.DictReader(io.StringIO("".join(gauss_fields_csv(fields, records.gauss_points)))))
    assert len(rows) == 16
    assert float(rows[3]["x_m"]) == doc["mesh"]["gauss_points"][3][0]
    assert float(rows[3]["micro_fabric_0_1"]) == fields["micro_fabric"][3][0][1]
    assert float(rows[3]["micro_solid_fraction"]) == fields["micro_solid_fraction"][3]


def test_conventions_name_one_sign_per_quantity():
    assert RESULT_CONVENTIONS["gauss.volumetric_strain_contraction_positive"]["sign"] == "contraction > 0"
    assert RESULT_CONVENTIONS["curve.volumetric_strain"]["definition"] == "1 - det F̄"
    assert {k for k in RESULT_CONVENTIONS if k.startswith("gauss.micro_")} == {f"gauss.micro_{k}" for k in MICRO_FIELDS}


def test_mirror_pair_reflects_the_fabric_back_and_sums_counts():
    # member 0: fabric with a shear part; its mirror copy (driven with M F M) has M Phi M
    phi = np.array([[[0.6, 0.1], [0.1, 0.4]]])
    g = {"micro_fabric": np.concatenate([phi, mirror_F(phi)]), "micro_broken_bonds": np.array([2, 3]),
         "micro_coordination": np.array([4.0, 5.0]), "micro_fabric_anisotropy": np.array([9.0, 9.0])}
    out = _merge_gauss_fields(g, 1)
    np.testing.assert_allclose(out["micro_fabric"], phi, rtol=1e-15)
    assert out["micro_fabric_anisotropy"][0] == pytest.approx(fabric_anisotropy(phi[0]), rel=1e-15)
    assert out["micro_broken_bonds"][0] == 5 and out["micro_coordination"][0] == 4.5
