"""CSV packing files: one disc per row, the periodic cell in a ``# cell:`` comment.

Format (written by :func:`format_packing_csv`, read by :func:`parse_csv`)::

    # femdem packing v1
    # cell: a_x a_y b_x b_y          (the two cell vectors [m], columns of h)
    id,x,y,z,r
    1,0.0123,0.0456,0,0.0011
    ...

The header row names the columns, in any order: ``x``, ``y`` and ``r`` (or ``radius``, or
``d`` / ``diameter``) are needed, ``id`` and ``z`` are optional (``z`` is not used: the discs lie
in the plane), other columns are ignored. Without a header row the columns are ``x, y, r``.
Lines starting with ``#`` other than ``# cell:`` are comments. Positions may lie outside the
cell (they are wrapped); with an ``id`` column the discs are taken in id order. Lengths in m.
Numbers are written with ``repr`` (at most 17 significant digits): a file read back gives the
same floats bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .packing_model import Packing, cell_comment, cell_from_comment, checked, integer_ids, num, numbers

__all__ = ["read_packing_csv", "parse_packing_csv", "write_packing_csv", "parse_csv", "format_packing_csv"]

_ALIASES = {"x": "x", "y": "y", "z": "z", "r": "r", "radius": "r", "d": "d", "diameter": "d", "id": "id"}


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _columns(names: list[str], k: int) -> dict[str, int]:
    """``{x|y|z|r|d|id: column}`` of a header row (line ``k``); ValueError if x, y or a size is missing."""
    cols: dict[str, int] = {}
    for j, name in enumerate(names):
        key = _ALIASES.get(name.lower())
        if key is None:
            continue
        if key in cols or (key in "rd" and ("r" in cols or "d" in cols)):
            raise ValueError(f"line {k}: column {name!r} given twice (or both a radius and a diameter)")
        cols[key] = j
    missing = [c for c in ("x", "y") if c not in cols] + ([] if "r" in cols or "d" in cols else ["r (or d)"])
    if missing:
        raise ValueError(f"line {k}: the header row has no column {', '.join(missing)} (got {','.join(names)})")
    return cols


def parse_csv(text: str) -> Packing:
    """The packing of a CSV file's text (unchecked: see :func:`femdem_protocol.packing_model.checked`)."""
    h = None
    cols: dict[str, int] | None = None
    what = "a row x,y,r"
    width = 3
    rows: list[list[float]] = []
    for k, line in enumerate(text.splitlines(), start=1):
        t = line.strip()
        if not t:
            continue
        if t.startswith("#"):
            cell = cell_from_comment(t[1:].strip(), k)
            h = cell if cell is not None else h
            continue
        parts = [q.strip() for q in t.split(",")]
        if cols is None and not rows and not _is_number(parts[0]):
            cols = _columns(parts, k)
            width = len(parts)
            what = f"a row {','.join(parts)}"
            continue
        if cols is not None:  # the named columns only: the others may hold anything
            if len(parts) != width:
                raise ValueError(f"line {k}: {what} needs {width} values, got {len(parts)}")
            parts = [parts[j] for j in sorted(cols.values())]
        rows.append(numbers(parts, k, len(parts) if cols is not None else 3, what, at_least=cols is None))
    c = {"x": 0, "y": 1, "r": 2} if cols is None else {key: sorted(cols.values()).index(j) for key, j in cols.items()}
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(c))
    radius = data[:, c["r"]].copy() if "r" in c else data[:, c["d"]] / 2.0
    ids = integer_ids(data[:, c["id"]] if "id" in c else None)
    return Packing(data[:, [c["x"], c["y"]]].copy(), radius, h, ids=ids)


def format_packing_csv(p: Packing) -> str:
    """The CSV text of ``p`` (header ``id,x,y,r``; ids 1..n unless ``p`` has its own)."""
    ids = np.arange(1, p.n + 1) if p.ids is None else p.ids
    lines = ["# femdem packing v1"]
    if p.h is not None:
        lines.append(cell_comment(p.h))
    if p.origin is not None and np.any(p.corner() != 0.0):
        lines.append(f"# origin of the cell: {num(p.corner()[0])} {num(p.corner()[1])} (not read back)")
    lines.append("id,x,y,r")
    lines += [f"{int(i)},{num(a)},{num(b)},{num(c)}" for i, (a, b), c in zip(ids, p.x, p.radius)]
    return "\n".join(lines) + "\n"


def write_packing_csv(path, h: np.ndarray, x: np.ndarray, radius: np.ndarray) -> None:
    """Write cell ``h`` (2, 2), positions ``x`` (n, 2) and radii (n,) [m]."""
    Path(path).write_text(format_packing_csv(Packing(np.asarray(x, float), np.asarray(radius, float), h)))


def read_packing_csv(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(h (2, 2), s (n, 2) reduced in [0, 1), radius (n,))`` of the file at ``path``;
    ValueError (naming the line, not the file) if the cell line is missing or a row is malformed."""
    return parse_packing_csv(Path(path).read_bytes())


def parse_packing_csv(blob: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`read_packing_csv` of the file's bytes (UTF-8 text)."""
    try:
        text = blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"not UTF-8 text (byte {exc.start})") from None
    return checked(parse_csv(text)).initial()
