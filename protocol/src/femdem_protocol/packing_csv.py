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

__all__ = ["read_packing_csv", "parse_packing_csv", "write_packing_csv"]


def write_packing_csv(path, h: np.ndarray, x: np.ndarray, radius: np.ndarray) -> None:
    """Write cell ``h`` (2, 2), positions ``x`` (n, 2) and radii (n,) [m] (17 digits)."""
    lines = [
        "# femdem packing v1",
        "# cell: " + " ".join(f"{v:.17g}" for v in (h[0, 0], h[1, 0], h[0, 1], h[1, 1])),
        "x,y,r",
    ]
    lines += [f"{a:.17g},{b:.17g},{c:.17g}" for (a, b), c in zip(x, radius)]
    Path(path).write_text("\n".join(lines) + "\n")


def read_packing_csv(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(h (2, 2), s (n, 2) reduced in [0, 1), radius (n,))`` of the file at ``path``;
    ValueError (naming the line, not the file) if the cell line is missing or a row is malformed."""
    return parse_packing_csv(Path(path).read_bytes())


def _numbers(tokens: list[str], k: int, count: int, what: str) -> list[float]:
    try:
        v = [float(q) for q in tokens]
    except ValueError:
        raise ValueError(f"line {k}: {what} must be numbers") from None
    if len(v) != count:
        raise ValueError(f"line {k}: {what} needs {count} numbers, got {len(v)}")
    if not all(np.isfinite(v)):
        raise ValueError(f"line {k}: {what} must be finite numbers")
    return v


def _cell_and_rows(text: str) -> tuple[np.ndarray | None, list[list[float]]]:
    """The ``# cell:`` matrix h (2, 2) [m] (None if the line is missing) and the rows ``x, y, r`` [m]."""
    h = None
    rows = []
    for k, line in enumerate(text.splitlines(), start=1):
        t = line.strip()
        if not t:
            continue
        if t.startswith("#"):
            body = t[1:].strip()
            if body.lower().startswith("cell:"):
                v = _numbers(body[5:].replace(",", " ").split(), k, 4, "'# cell: a_x a_y b_x b_y'")
                h = np.array([[v[0], v[2]], [v[1], v[3]]])
            continue
        parts = [q.strip() for q in t.split(",")]
        if parts[:3] == ["x", "y", "r"]:
            continue
        rows.append(_numbers(parts[:3], k, 3, "a row x,y,r"))
    return h, rows


def parse_packing_csv(blob: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`read_packing_csv` of the file's bytes (UTF-8 text)."""
    try:
        text = blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"not UTF-8 text (byte {exc.start})") from None
    h, rows = _cell_and_rows(text)
    if h is None:
        raise ValueError("missing '# cell: a_x a_y b_x b_y' header line")
    if abs(np.linalg.det(h)) <= 0.0:
        raise ValueError("degenerate cell")
    data = np.asarray(rows, dtype=float).reshape(-1, 3)
    if data.shape[0] == 0:
        raise ValueError("no discs (rows x,y,r)")
    if np.any(data[:, 2] <= 0.0):
        raise ValueError("radii must be > 0")
    s = np.linalg.solve(h, data[:, :2].T).T % 1.0
    return h, s, data[:, 2].copy()
