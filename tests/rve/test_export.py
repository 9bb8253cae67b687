"""``femdem export`` (issue 23 point 4): an RVE snapshot's discs to CSV, LAMMPS data and YADE text and
back bit for bit (x = h s as the VTU writer computes it, radii, cell), the disc VTU with the cell as
field data, a packing file converted, and bad sources exit 2 with nothing written."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import meshio
import numpy as np
import pytest

from femdem_protocol.packing_files import read_packing
from femdem_protocol.scene import load_scene, parse_scene, scene_to_dict
from femdem_rve.export import packing_of_source, packing_of_state, same_discs
from femdem_rve.from_scene import prepare_from_scene
from femdem_rve.runs.vtk import write_rve_vtk
from femdem_rve.snapshot import encode

ROOT = Path(__file__).resolve().parents[2]
FEMDEM = Path(sys.executable).with_name("femdem")


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory) -> tuple[Path, object]:
    """A prepared 100-disc RVE (its cell sheared a little by the servo) as a snapshot file."""
    d = scene_to_dict(load_scene(ROOT / "scenes" / "biaxial-dem-packing-file.toml"))
    state, _ = prepare_from_scene(parse_scene(d), base_dir=ROOT / "scenes")
    assert state.h[1, 0] != 0.0  # the general triclinic LAMMPS box is exercised
    path = tmp_path_factory.mktemp("snap") / "rve.snapshot"
    path.write_bytes(encode(state))
    return path, state


def femdem(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(FEMDEM), *args], cwd=cwd, capture_output=True, timeout=300, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize("fmt", ["csv", "lammps", "yade"])
def test_snapshot_export_reads_back_bit_for_bit(tmp_path, snapshot, fmt) -> None:
    path, state = snapshot
    done = femdem(tmp_path, "export", str(path), "--format", fmt, "--out", "p.out")
    assert done.returncode == 0, done.stderr.decode()
    p = read_packing((tmp_path / "p.out").read_bytes())
    x = (state.h @ state.s.T).T
    assert p.x.tobytes() == x.tobytes() and p.radius.tobytes() == state.radius.tobytes()
    assert p.h.tobytes() == state.h.tobytes()
    np.testing.assert_allclose(p.reduced(), state.s, rtol=0, atol=1e-14)  # s back from x: to rounding
    # and the exported file exported again is the same file
    again = femdem(tmp_path, "export", "p.out", "--format", fmt, "--out", "q.out")
    assert again.returncode == 0 and same_discs(read_packing((tmp_path / "q.out").read_bytes()), p)
    if fmt != "lammps":  # the LAMMPS density column is mass / (4/3 pi r^3): rounded, then recomputed
        assert (tmp_path / "q.out").read_bytes() == (tmp_path / "p.out").read_bytes()


def test_disc_vtu_carries_the_cell(tmp_path, snapshot) -> None:
    _, state = snapshot
    discs, _ = write_rve_vtk(state, tmp_path, "0")
    m = meshio.read(discs)
    h = state.h
    assert m.field_data["cell_vectors"].tolist() == [[h[0, 0], h[1, 0], 0.0], [h[0, 1], h[1, 1], 0.0]]
    assert m.field_data["cell_origin"].tolist() == [[0.0, 0.0, 0.0]]
    done = femdem(tmp_path, "export", str(snapshot[0]), "--format", "vtu", "--out", "d.vtu")
    assert done.returncode == 0 and meshio.read(tmp_path / "d.vtu").field_data["cell_vectors"].shape == (2, 3)


def test_state_and_source_agree(snapshot) -> None:
    path, state = snapshot
    p, what = packing_of_source(path)
    assert same_discs(p, packing_of_state(state)) and "snapshot" in what


@pytest.mark.parametrize("args, names", [
    (["nope.snapshot"], ["SOURCE", "no such file"]),
    (["junk.bin"], ["SOURCE", "neither an RVE snapshot"]),
    (["junk.bin", "--format", "xyz"], ["--format", "got 'xyz'"]),
    (["FDRV.bin"], ["SOURCE", "damaged snapshot"]),
])
def test_bad_sources_exit_2(tmp_path, args, names) -> None:
    (tmp_path / "junk.bin").write_text("root:x:0:0\n")
    (tmp_path / "FDRV.bin").write_bytes(b"FDRV\x01\x00")
    done = femdem(tmp_path, "export", *args, "--out", "o.csv")
    text = (done.stdout + done.stderr).decode()
    assert done.returncode == 2 and "Traceback" not in text, text
    assert all(n in text for n in names), text
    assert not (tmp_path / "o.csv").exists()


def test_existing_out_needs_force(tmp_path) -> None:
    src = ROOT / "scenes" / "data" / "rve-100-discs.csv"
    (tmp_path / "o.csv").write_text("keep")
    done = femdem(tmp_path, "export", str(src), "--out", "o.csv")
    assert done.returncode == 2 and b"--force" in done.stderr and (tmp_path / "o.csv").read_text() == "keep"
    assert femdem(tmp_path, "export", str(src), "--out", "o.csv", "--force").returncode == 0
    assert same_discs(read_packing((tmp_path / "o.csv").read_bytes()), read_packing(src.read_bytes()))
