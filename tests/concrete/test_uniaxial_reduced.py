"""Uniaxial tests on reduced gradings (full specimen outlines, dense packing, d_min = 2-4 mm):
strength of the order of the paper's (with the calibrated stress scale), tension/compression
ratio, crack orientation, bounded post-peak."""
import tomllib
from pathlib import Path

import numpy as np
import pytest

from femdem_macro.reproduce_concrete import COMP, uniaxial_case

ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def comp():
    return uniaxial_case("compression", 2e-3, keep=True)


@pytest.fixture(scope="module")
def tens():
    return uniaxial_case("tension", 2e-3, keep=True)


@pytest.fixture(scope="module")
def tens_same():
    return uniaxial_case("tension", 2e-3, keep=True, **COMP)


def _work(case, width, height):
    r = case["_res"]
    return width * height * abs(np.trapezoid(r.stress, r.strain))


def test_compressive_strength_of_the_papers_order(comp):
    """Paper: about 15 MPa; accepted 15 MPa within a factor 1.6 (9.4 - 24 MPa)."""
    assert 15e6 / 1.6 < comp["peak_stress"] < 15e6 * 1.6
    assert 5e-4 < comp["strain_at_peak"] < 1e-2


def test_tension_compression_ratio(comp, tens, tens_same):
    """The paper's two parameter sets (tension c = 1.0, t = 0.5 MPa): f_t / f_c in [1/14, 1/7]
    (concrete: about 1/8 - 1/12); the same set in both tests makes tension relatively stronger
    (the ratio scales with the bond strengths, about 2.5 times)."""
    ratio = tens["peak_stress"] / comp["peak_stress"]
    assert 1 / 14 < ratio < 1 / 7
    assert 2.0 < tens_same["peak_stress"] / tens["peak_stress"] < 3.0


def test_crack_orientation(comp, tens_same):
    """Compression: broken-bond normals mostly horizontal (vertical cracks), <n_x^2> above the
    fabric's by 0.05; tension: mostly vertical (a horizontal crack), <n_x^2> < 0.35."""
    assert comp["crack"]["nx2_broken"] > comp["crack"]["nx2_all"] + 0.05
    assert tens_same["crack"]["nx2_broken"] < 0.35


def test_post_peak_softening_is_bounded(comp, tens_same):
    """No NaN, the curve falls below 60 % of the peak after it, kinetic energy <= platen work."""
    for case, (w, h) in ((comp, (0.10, 0.10)), (tens_same, (0.06, 0.15))):
        r = case["_res"]
        assert case["finite"] and np.all(np.isfinite(r.kinetic))
        s = np.abs(r.stress)
        i = int(np.argmax(s))
        assert i < len(s) - 1 and s[i:].min() < 0.6 * s[i]
        assert r.kinetic.max() <= _work(case, w, h)


@pytest.mark.parametrize("name", ["concrete-compression", "concrete-tension"])
def test_scene_runs_reduced(name, tmp_path):
    """The scene file, with d_min = 4 mm, runs end to end: results.json, figures, VTK."""
    from femdem_protocol.scene import scene_adapter

    from femdem_macro.run_specimen import run_specimen_scene

    data = tomllib.loads((ROOT / "scenes" / f"{name}.toml").read_text())
    data["material"]["d_min"] = 4e-3
    scene = scene_adapter.validate_python(data)
    summary = run_specimen_scene(scene, tmp_path)
    assert (tmp_path / "results.json").exists()
    assert all(Path(p).exists() for p in summary["figures"] + summary["paraview"])
    assert summary["peak_stress"] > 0 and summary["finite"]
