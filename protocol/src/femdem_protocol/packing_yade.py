"""YADE's text export of spheres (``yade.export.textExt``, read by ``yade.ymport.text``): a packing in and out.

The file is whitespace-separated columns, one sphere a line, after an optional ``#format NAME``
line; the formats read are ``x_y_z_r`` (the default), ``x_y_z_r_matId`` and ``id_x_y_z_r_matId``.
Other ``#`` lines are comments, except ``# cell: a_x a_y b_x b_y``, the periodic cell's two
vectors [m] (YADE writes none: add it by hand from ``O.cell.hSize``, whose first two columns
are a and b). z is not used (the discs lie in the plane). Lengths in m.

:func:`format_yade_text` writes ``#format x_y_z_r``, the cell line and tab-separated rows with
``repr`` numbers (YADE's own ``%g`` keeps 6 digits; these read back bit for bit).
"""

from __future__ import annotations

import numpy as np

from .packing_model import Packing, cell_comment, cell_from_comment, integer_ids, num, numbers

__all__ = ["parse_yade_text", "format_yade_text", "YADE_FORMATS"]

YADE_FORMATS = {
    "x_y_z_r": ("x", "y", "z", "r"),
    "x_y_z_r_matId": ("x", "y", "z", "r", "matId"),
    "id_x_y_z_r_matId": ("id", "x", "y", "z", "r", "matId"),
}
"""The ``#format`` names read and their columns."""


def parse_yade_text(text: str) -> Packing:
    """The packing of a YADE text export (unchecked)."""
    h = None
    cols = YADE_FORMATS["x_y_z_r"]
    rows: list[list[float]] = []
    for k, line in enumerate(text.splitlines(), start=1):
        t = line.strip()
        if not t:
            continue
        if t.startswith("#"):
            body = t[1:].strip()
            if body.startswith("format") and not rows:
                name = body[6:].strip()
                if name not in YADE_FORMATS:
                    raise ValueError(f"line {k}: YADE format {name!r} is not read (only {', '.join(YADE_FORMATS)})")
                cols = YADE_FORMATS[name]
                continue
            cell = cell_from_comment(body, k)
            h = cell if cell is not None else h
            continue
        rows.append(numbers(t.split(), k, len(cols), f"a row {' '.join(cols)}", at_least=True))
    data = np.asarray(rows, dtype=float).reshape(len(rows), len(cols))
    j = {c: i for i, c in enumerate(cols)}
    ids = integer_ids(data[:, j["id"]] if "id" in j else None)
    return Packing(data[:, [j["x"], j["y"]]].copy(), data[:, j["r"]].copy(), h, ids=ids)


def format_yade_text(p: Packing) -> str:
    """The ``x_y_z_r`` text of ``p``, with its cell line (z = 0)."""
    lines = ["#format x_y_z_r"]
    if p.h is not None:
        lines.append(cell_comment(p.h))
    lines += [f"{num(a)}\t{num(b)}\t0.0\t{num(c)}" for (a, b), c in zip(p.x, p.radius)]
    return "\n".join(lines) + "\n"
