"""CSV packings (femdem_protocol.packing_csv): the parse that preflight and the RVE preparation share."""
from __future__ import annotations

import re

import numpy as np
import pytest

from femdem_protocol.packing_csv import parse_packing_csv, read_packing_csv, write_packing_csv

GOOD = b"# femdem packing v1\n# cell: 0.01 0 0 0.02\nx,y,r\n0.002,0.003,0.001\n# a comment\n\n0.012,0.025,0.0015\n"


def test_cell_reduced_positions_and_radii():
    h, s, r = parse_packing_csv(GOOD)
    assert np.array_equal(h, [[0.01, 0.0], [0.0, 0.02]])
    assert np.allclose(s, [[0.2, 0.15], [0.2, 0.25]], rtol=0, atol=1e-15)  # the second wrapped into the cell
    assert np.array_equal(r, [0.001, 0.0015])


def test_written_file_reads_back(tmp_path):
    h = np.array([[0.01, 0.002], [0.0, 0.02]])
    x = np.array([[0.001, 0.002], [0.005, 0.011]])
    write_packing_csv(tmp_path / "p.csv", h, x, np.array([0.001, 0.002]))
    h2, s2, r2 = read_packing_csv(tmp_path / "p.csv")
    assert np.array_equal(h2, h) and np.allclose(h2 @ s2.T, x.T, rtol=0, atol=1e-17) and np.array_equal(r2, [0.001, 0.002])


@pytest.mark.parametrize("blob, message", [
    (b"\xff\xfe", "not UTF-8 text (byte 0)"),
    (b"x,y,r\n0.1,0.1,0.01\n", "missing '# cell: a_x a_y b_x b_y' header line"),
    (b"# cell: 1 0 0\n", "line 1: '# cell: a_x a_y b_x b_y' needs 4 numbers, got 3"),
    (b"# cell: 1 0 0 one\n", "line 1: '# cell: a_x a_y b_x b_y' must be numbers"),
    (b"# cell: 1 0 2 0\n0.1,0.1,0.01\n", "degenerate cell"),
    (b"# cell: 1 0 0 1\nx,y,r\n", "no discs (rows x,y,r)"),
    (b"# cell: 1 0 0 1\n0.1,0.1\n", "line 2: a row x,y,r needs 3 numbers, got 2"),
    (b"# cell: 1 0 0 1\n0.1,nan,0.1\n", "line 2: a row x,y,r must be finite numbers"),
    (b"# cell: 1 0 0 1\n0.1,0.1,0\n", "radii must be > 0"),
])
def test_malformed_packing_names_the_problem(blob, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        parse_packing_csv(blob)
