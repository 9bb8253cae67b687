"""CSV packing files: discs ``x, y, r`` [m] with the periodic cell in a header.

Format (written by :func:`write_packing_csv`, read by :func:`read_packing_csv`)::

    # femdem packing v1
    # cell: a_x a_y b_x b_y          (the two cell vectors [m], columns of h)
    x,y,r
    0.0123,0.0456,0.0011
    ...

Lines starting with ``#`` other than ``# cell:`` are comments; the ``x,y,r`` header
row is optional.  Positions may lie outside the cell (they are wrapped).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["read_packing_csv", "write_packing_csv"]


def write_packing_csv(path, h: np.ndarray, x: np.ndarray, radius: np.ndarray) -> None:
    """Write cell ``h`` (2, 2), positions ``x`` (n, 2) and radii (n,) [m] (17 digits)."""
    lines = ["# femdem packing v1",
             "# cell: " + " ".join(f"{v:.17g}" for v in (h[0, 0], h[1, 0], h[0, 1], h[1, 1])),
             "x,y,r"]
    lines += [f"{a:.17g},{b:.17g},{c:.17g}" for (a, b), c in zip(x, radius)]
    Path(path).write_text("\n".join(lines) + "\n")


def read_packing_csv(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(h (2, 2), s (n, 2) reduced in [0, 1), radius (n,))``; ValueError if the
    cell line is missing or a row is malformed."""
    h = None
    rows = []
    for k, line in enumerate(Path(path).read_text().splitlines(), start=1):
        t = line.strip()
        if not t:
            continue
        if t.startswith("#"):
            body = t[1:].strip()
            if body.lower().startswith("cell:"):
                v = [float(q) for q in body[5:].replace(",", " ").split()]
                if len(v) != 4:
                    raise ValueError(f"{path}:{k}: '# cell:' needs 4 numbers a_x a_y b_x b_y")
                h = np.array([[v[0], v[2]], [v[1], v[3]]])
            continue
        parts = [q.strip() for q in t.split(",")]
        if parts[:3] == ["x", "y", "r"]:
            continue
        if len(parts) < 3:
            raise ValueError(f"{path}:{k}: expected x,y,r")
        rows.append([float(parts[0]), float(parts[1]), float(parts[2])])
    if h is None:
        raise ValueError(f"{path}: missing '# cell: a_x a_y b_x b_y' header line")
    if abs(np.linalg.det(h)) <= 0.0:
        raise ValueError(f"{path}: degenerate cell")
    data = np.asarray(rows, dtype=float).reshape(-1, 3)
    if np.any(data[:, 2] <= 0.0):
        raise ValueError(f"{path}: radii must be > 0")
    s = np.linalg.solve(h, data[:, :2].T).T % 1.0
    return h, s, data[:, 2].copy()
