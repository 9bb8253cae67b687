"""Packing files in three formats (femdem_protocol.packing_files): each read with its columns in any
order, a hand-written LAMMPS data file, round trips bit for bit, and the problems named."""
from __future__ import annotations

import numpy as np
import pytest

from femdem_protocol.packing_files import FORMATS, Packing, format_packing, packing_format, read_packing
from femdem_protocol.packing_lammps import restricted_frame

H = np.array([[0.01, 0.002], [0.0, 0.02]])
X = np.array([[0.002, 0.003], [0.012, 0.025], [0.004, 0.011]])
R = np.array([0.001, 0.0015, 0.00125])


def same(p: Packing, x=X, r=R, h=H) -> bool:
    return p.x.tobytes() == np.asarray(x).tobytes() and p.radius.tobytes() == np.asarray(r).tobytes() \
        and p.h.tobytes() == np.asarray(h).tobytes()


@pytest.mark.parametrize("header, row", [
    ("x,y,r", lambda i, x, y, r: f"{x},{y},{r}"),
    ("r,y,x", lambda i, x, y, r: f"{r},{y},{x}"),
    ("id,z,diameter,x,y", lambda i, x, y, r: f"{i},0,{float(2 * r)!r},{x},{y}"),
    ("Y, radius, colour, X, ID", lambda i, x, y, r: f"{y}, {r}, red, {x}, {i}"),
])
def test_csv_named_columns_in_any_order(header, row):
    text = "# cell: 0.01 0 0.002 0.02\n" + header + "\n" + "\n".join(
        row(i + 1, x, y, r) for i, ((x, y), r) in enumerate(zip(X, R))) + "\n"
    assert packing_format(text) == "csv"
    assert same(read_packing(text.encode()))


def test_csv_ids_give_the_order():
    text = "# cell: 0.01 0 0.002 0.02\nid,x,y,r\n" + "\n".join(
        f"{i},{x},{y},{r}" for i, ((x, y), r) in zip((3, 1, 2), zip(X, R)))
    p = read_packing(text.encode())
    assert list(p.ids) == [1, 2, 3] and same(p, X[[1, 2, 0]], R[[1, 2, 0]])


# A LAMMPS data file written by hand as `write_data` lays it out: title, header keywords with
# comments, a Masses-free sphere file, an Atoms section out of id order, image flags on atom 2,
# a Velocities section after it.
LAMMPS = """LAMMPS data file via write_data, version 2 Aug 2023, timestep = 0, units = si

3 atoms
1 atom types

0 0.01 xlo xhi
0 0.02 ylo yhi
-0.001 0.001 zlo zhi
0.002 0 0 xy xz yz

Atoms # sphere

3 1 0.0025 2600 0.004 0.011 0 0 0 0
1 1 0.002 2600 0.002 0.003 0 0 0 0
2 1 0.003 1300 0.0 0.005 0 1 1 0

Velocities

1 0 0 0 0 0 0
2 0 0 0 0 0 0
3 0 0 0 0 0 0
"""


def test_lammps_hand_written_sample():
    assert packing_format(LAMMPS) == "lammps"
    p = read_packing(LAMMPS.encode())
    assert list(p.ids) == [1, 2, 3]
    np.testing.assert_array_equal(p.h, H)
    np.testing.assert_array_equal(p.corner(), [0.0, 0.0])
    np.testing.assert_array_equal(p.radius, R)
    # atom 2: (0, 0.005) + 1 a + 1 b = (0 + 0.01 + 0.002, 0.005 + 0 + 0.02)
    np.testing.assert_allclose(p.x, X, rtol=0, atol=1e-18)
    # mass = density 4/3 pi r^3 (the sphere style, also in 2d)
    np.testing.assert_allclose(p.mass, [2600, 1300, 2600] * (4 / 3 * np.pi * R**3), rtol=1e-15)


def test_lammps_general_triclinic_and_other_styles():
    text = ("title\n\n2 atoms\navec 0.01 0.001 0\nbvec 0.002 0.02 0\ncvec 0 0 1\n0.5 0.25 -0.5 abc origin\n\n"
            "Atoms # sphere\n\n1 1 0.002 1 0.6 0.3 0\n2 1 0.002 1 0.505 0.26 0\n")
    p = read_packing(text.encode())
    np.testing.assert_array_equal(p.h, [[0.01, 0.002], [0.001, 0.02]])
    np.testing.assert_array_equal(p.corner(), [0.5, 0.25])
    with pytest.raises(ValueError, match="atom_style 'atomic'"):
        read_packing(text.replace("# sphere", "# atomic").encode())
    with pytest.raises(ValueError, match="the header says 3 atoms, the Atoms section has 2"):
        read_packing(text.replace("2 atoms", "3 atoms").encode())
    with pytest.raises(ValueError, match="line 11: an atom_style sphere line has 7 or 10 values"):
        read_packing(text.replace("1 1 0.002 1 0.6 0.3 0", "1 1 0.002 0.6 0.3 0").encode())


def test_yade_text_formats():
    rows = "\n".join(f"{x}\t{y}\t0.5\t{r}" for (x, y), r in zip(X, R))
    text = "#format x_y_z_r\n# cell: 0.01 0 0.002 0.02\n" + rows + "\n"
    assert packing_format(text) == "yade" and same(read_packing(text.encode()))
    text = "#format id_x_y_z_r_matId\n# cell: 0.01 0 0.002 0.02\n" + "\n".join(
        f"{i} {x} {y} 0 {r} 7" for i, ((x, y), r) in zip((0, 1, 2), zip(X, R)))
    assert same(read_packing(text.encode()))
    with pytest.raises(ValueError, match=r"missing '# cell: a_x a_y b_x b_y' header line \(read as YADE text\)"):
        read_packing(rows.encode())
    with pytest.raises(ValueError, match="YADE format 'x_y_r' is not read"):
        read_packing(b"#format x_y_r\n1 2 3\n")


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("sheared", [False, True])
def test_round_trip_bit_for_bit(fmt, sheared):
    rng = np.random.default_rng(7)
    h = np.array([[0.0331, 1.9e-5 if sheared else 0.0], [2.1e-5, 0.0328]]).T  # h[1, 0] = 0 unless sheared
    x = (h @ rng.random((50, 2)).T).T  # as a snapshot's x = h s, 17 significant digits
    r = rng.uniform(2.5e-4, 1e-3, 50)
    p = Packing(x, r, h, mass=rng.uniform(1e-3, 1e-2, 50))
    text = format_packing(p, fmt)
    assert packing_format(text) == fmt
    q = read_packing(text.encode())
    assert same(q, x, r, h)
    assert format_packing(q, fmt) == text or fmt == "lammps"  # lammps: the density column rounds
    if fmt == "lammps":
        assert ("avec" in text) == sheared
        np.testing.assert_allclose(q.mass, p.mass, rtol=1e-15)


def test_rotated_lammps_frame_keeps_the_packing():
    h = np.array([[0.03, 0.001], [0.002, 0.029]])
    p = Packing((h @ np.random.default_rng(1).random((20, 2)).T).T, np.full(20, 1e-3), h)
    q = read_packing(format_packing(p, "lammps", rotate=True).encode())
    assert q.h[1, 0] == 0.0 and q.h[0, 0] > 0 and q.h[1, 1] > 0
    np.testing.assert_allclose(q.h.T @ q.h, h.T @ h, rtol=1e-14)  # same metric: a rotation
    np.testing.assert_allclose(q.reduced(), p.reduced(), atol=1e-12)
    assert restricted_frame(Packing(p.x, p.radius)).h is None
