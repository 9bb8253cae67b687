"""Scene -> DemParams / prepared RVE mapping, on every scene in scenes/ (reduced size)."""
from pathlib import Path

import numpy as np
import pytest

from femdem_protocol.scene import load_scene, parse_scene, scene_to_dict
from femdem_rve.from_scene import params_from_dict, params_from_scene, params_to_dict, prepare_from_scene

SCENES = sorted((Path(__file__).parents[2] / "scenes").glob("*.toml"))


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_scene_maps_to_params(path):
    scene = load_scene(path)
    p = params_from_scene(scene)
    assert p.friction_deg == scene.material.contact.friction_deg
    assert p.viscous == scene.physics.viscous_damping
    assert params_from_dict(params_to_dict(p)) == p


def test_unknown_param_key_refused():
    with pytest.raises(ValueError, match="unknown"):
        params_from_dict({"friction": 30.0})


def test_prepare_reduced_biaxial_scene():
    scene = load_scene(Path(__file__).parents[2] / "scenes" / "biaxial-dem.toml")
    d = scene_to_dict(scene)
    d["material"]["n_grains"] = 60
    d["material"]["d_min"] = 2e-3
    d["material"]["d_max"] = 8e-3
    small = parse_scene(d)
    st, prov = prepare_from_scene(small, seed_offset=2)
    assert st.n == 60 and prov["seed"] == scene.material.seed + 2
    assert prov["p0_reached"] == pytest.approx(scene.material.preparation.p0, rel=0.011)
    assert st.radius.min() >= 1e-3 and st.radius.max() <= 4e-3


def test_packing_file_round_trip_and_scene(tmp_path):
    from femdem_protocol.packing_csv import read_packing_csv, write_packing_csv
    rng = np.random.default_rng(3)
    h = np.array([[0.03, 0.004], [0.0, 0.028]])
    s = rng.random((40, 2))
    r = rng.uniform(1e-3, 2e-3, 40)
    write_packing_csv(tmp_path / "p.csv", h, (s @ h.T) + h[:, 0], r)   # shifted by a cell vector
    h2, s2, r2 = read_packing_csv(tmp_path / "p.csv")
    np.testing.assert_array_equal(h2, h)
    np.testing.assert_array_equal(r2, r)
    np.testing.assert_allclose(s2, s, atol=1e-12)
    scene = load_scene(Path(__file__).parents[2] / "scenes" / "biaxial-dem.toml")
    d = scene_to_dict(scene)
    d["material"]["preparation"]["packing_file"] = "p.csv"
    d["material"]["preparation"]["solid_fraction_initial"] = 0.5
    # This random file packing (heavy initial overlaps, a sheared cell) is compacted at the soft
    # stiffness the test was written for; at the scene's E = 2e10 Pa its compaction does not
    # converge within the step cap (a known limitation, reported on the DEM issue).
    d["material"]["contact"]["E"] = 1.0e9
    st, prov = prepare_from_scene(parse_scene(d), base_dir=tmp_path)
    assert st.n == 40 and prov["packing"].endswith("p.csv")
    assert np.sort(st.radius).tobytes() == np.sort(r).tobytes()
    assert prov["p0_reached"] == pytest.approx(scene.material.preparation.p0, rel=0.011)
    with pytest.raises(ValueError, match="cell"):
        (tmp_path / "bad.csv").write_text("x,y,r\n0,0,1e-3\n")
        read_packing_csv(tmp_path / "bad.csv")
