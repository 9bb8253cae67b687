"""Issue 23 point 3: the files a scene names are checked before anything is written, by ``femdem
validate`` and ``femdem run`` alike (exit 2 naming the field, no output folder): a missing packing or
mesh, a mesh whose cells are not ``macro.element``'s, a face that is no physical group of the mesh,
a YADE file without its cell. A packing whose disc count differs from ``material.n_grains`` is noted
(exit 0): the file is the RVE's discs, the field is not used."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from femdem_macro.preflight import element_cell_types

ROOT = Path(__file__).resolve().parents[2]
FEMDEM = Path(sys.executable).with_name("femdem")
GMSH_PLATE = (ROOT / "scenes" / "elastic-plate-gmsh.toml").read_text(encoding="utf-8")
PACKED = (ROOT / "scenes" / "biaxial-dem-packing-file.toml").read_text(encoding="utf-8")

# Gmsh 2.2 ASCII, written by hand: a 0.05 m square of two triangles, line groups bottom, top, left
TRIANGLES = (ROOT / "tests" / "data" / "two-triangles.msh").read_text(encoding="utf-8")


def femdem(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(FEMDEM), *args], cwd=cwd, capture_output=True, timeout=300, stdin=subprocess.DEVNULL)


def refused(done: subprocess.CompletedProcess, cwd: Path, *names: str) -> None:
    text = (done.stdout + done.stderr).decode("utf-8", "replace")
    assert done.returncode == 2, text
    assert "Traceback" not in text, text
    for name in names:
        assert name in text, f"{name!r} not in:\n{text}"
    assert not (cwd / "o").exists() and not (cwd / "out").exists(), "something was written"


def plate(cwd: Path, **subs: str) -> str:
    """The Gmsh plate scene with its mesh copied into ``cwd/data`` and ``subs`` replaced."""
    (cwd / "data").mkdir(exist_ok=True)
    (cwd / "data" / "plate-q8.msh").write_bytes((ROOT / "scenes" / "data" / "plate-q8.msh").read_bytes())
    (cwd / "data" / "tri.msh").write_text(TRIANGLES)
    text = GMSH_PLATE
    for old, new in subs.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def packed(cwd: Path, packing: str, **subs: str) -> str:
    (cwd / "data").mkdir(exist_ok=True)
    (cwd / "data" / "p.txt").write_text(packing)
    text = PACKED.replace('"data/rve-100-discs.csv"', '"data/p.txt"')
    for old, new in subs.items():
        text = text.replace(old, new)
    return text


CASES = {
    "mesh-missing": (lambda d: plate(d, **{"data/plate-q8.msh": "nope.msh"}), ["macro.mesh.path", "no such file"]),
    "triangles-for-Q8": (lambda d: plate(d, **{"data/plate-q8.msh": "data/tri.msh"}), ["macro.element", "triangle"]),
    "quad8-for-Q4": (
        lambda d: plate(d, **{'element = "Q8"': 'element = "Q4"', '"3x3"': '"2x2"'}),
        ["macro.element", "'Q4' (quad cells)", "quad8 cells", "macro.element = 'Q8'"],
    ),
    "face-sidee": (
        lambda d: plate(d, **{'face = "right"': 'face = "sidee"'}),
        ["macro.displacements.0.face", "sidee", "left"],
    ),
    "pressure-face": (lambda d: plate(d, **{'face = "left"': 'face = "west"'}), ["macro.pressures.0.face", "west"]),
    "packing-missing": (
        lambda d: PACKED.replace("rve-100-discs.csv", "nope.csv"),
        ["material.preparation.packing_file", "no such file", "nope.csv"],
    ),
    "packing-yade-without-cell": (
        lambda d: packed(d, "0.001 0.002 0 0.0005\n0.004 0.003 0 0.0005\n"),
        ["material.preparation.packing_file", "# cell:", "read as YADE text"],
    ),
    "packing-lammps-atomic": (
        lambda d: packed(d, "t\n\n1 atoms\n0 1 xlo xhi\n0 1 ylo yhi\n\nAtoms # atomic\n\n1 1 0.5 0.5 0\n"),
        ["material.preparation.packing_file", "atom_style 'atomic'", "line 7"],
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_validate_and_run_refuse_naming_the_field(tmp_path: Path, case: str) -> None:
    scene, names = CASES[case]
    (tmp_path / "scene.toml").write_text(scene(tmp_path))
    refused(femdem(tmp_path, "validate", "scene.toml"), tmp_path, *names)
    refused(femdem(tmp_path, "run", "scene.toml", "--out", "o", "--workers", "0"), tmp_path, *names)


def test_element_types_come_from_the_fe_code() -> None:
    types = element_cell_types()
    assert types["Q4"] == "quad" and types["Q8"] == "quad8"
    assert set(types) >= {"Q4", "Q8"}  # T3/T6 join when the scene schema has them


def test_example_scenes_validate(tmp_path: Path) -> None:
    for name in ("elastic-plate-gmsh.toml", "biaxial-dem-packing-file.toml"):
        done = femdem(tmp_path, "validate", str(ROOT / "scenes" / name))
        assert done.returncode == 0 and not done.stderr, done.stderr.decode()


def test_disc_count_other_than_n_grains_is_noted(tmp_path: Path) -> None:
    """The 100-disc packing with n_grains = 400 and d_min/d_max set: exit 0, each overridden field named."""
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "rve-100-discs.csv").write_bytes((ROOT / "scenes/data/rve-100-discs.csv").read_bytes())
    text = re.sub(r"n_grains = 100[^\n]*", "n_grains = 400\nd_min = 0.5e-3\nd_max = 16e-3", PACKED)
    (tmp_path / "scene.toml").write_text(text)
    done = femdem(tmp_path, "validate", "scene.toml")
    err = done.stderr.decode()
    assert done.returncode == 0, err
    assert "material.n_grains: overridden: the packing file holds 100 discs (the scene says 400)" in err
    assert "material.d_min: overridden" in err and "material.d_max: overridden" in err


def test_run_notes_the_overridden_fields_too(tmp_path: Path) -> None:
    """``femdem run`` prints the notes ``femdem validate`` prints, before it runs (a short run)."""
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "rve-100-discs.csv").write_bytes((ROOT / "scenes/data/rve-100-discs.csv").read_bytes())
    text = re.sub(r"n_grains = 100[^\n]*", "n_grains = 400", PACKED)
    text = re.sub(r"\naxial_strain = [^\n]*", "\naxial_strain = 0.002", text)
    (tmp_path / "scene.toml").write_text(text)
    done = femdem(tmp_path, "run", "scene.toml", "--out", "run")
    err = done.stderr.decode()
    assert done.returncode == 0, err
    assert (
        "note scene.toml: material.n_grains: overridden: the packing file holds 100 discs (the scene says 400)" in err
    )
    assert (tmp_path / "run" / "results.json").exists()
