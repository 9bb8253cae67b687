"""Packing files in three formats, told apart by their content: CSV, LAMMPS data, YADE text.

=========  ==============================================  ==========================================
format     looks like                                      module
=========  ==============================================  ==========================================
``csv``    rows of comma-separated numbers, a header row   :mod:`femdem_protocol.packing_csv`
           naming the columns (x, y, r | d, optional
           id, z), the cell in ``# cell: a_x a_y b_x b_y``
``lammps`` a ``N atoms`` header line and an ``Atoms``      :mod:`femdem_protocol.packing_lammps`
           section (``atom_style sphere``), the box in
           the header
``yade``   whitespace-separated ``x y z r`` rows           :mod:`femdem_protocol.packing_yade`
           (``yade.export.textExt``), the cell in a
           ``# cell:`` comment
=========  ==============================================  ==========================================

:func:`read_packing` reads any of them (``material.preparation.packing_file``),
:func:`format_packing` writes one (``femdem export``). Lengths in m. Every format is written with
``repr`` numbers, so ``read_packing(format_packing(p, fmt))`` gives ``p``'s positions, radii and
cell bit for bit.
"""

from __future__ import annotations

from .packing_csv import format_packing_csv, parse_csv
from .packing_lammps import format_lammps_data, looks_like_lammps, parse_lammps_data
from .packing_model import Packing, checked
from .packing_yade import format_yade_text, parse_yade_text

__all__ = ["FORMATS", "Packing", "packing_format", "read_packing", "format_packing", "SUFFIXES"]

FORMATS = ("csv", "lammps", "yade")
"""The packing file formats."""

SUFFIXES = {"csv": ".csv", "lammps": ".data", "yade": ".txt"}
"""The file suffix ``femdem export`` gives each format."""

_NAMES = {"csv": "CSV", "lammps": "LAMMPS data file", "yade": "YADE text"}
_ROWS = {"csv": "rows x,y,r", "lammps": "Atoms lines", "yade": "rows x y z r"}


def packing_format(text: str) -> str:
    """``'lammps'``, ``'csv'`` or ``'yade'``: the format ``text`` is read as."""
    if looks_like_lammps(text):
        return "lammps"
    for line in text.splitlines():
        t = line.strip()
        if t and not t.startswith("#"):
            return "csv" if "," in t else "yade"
    return "yade" if any(ln.strip().startswith("#format") for ln in text.splitlines()) else "csv"


def read_packing(blob: bytes, *, periodic: bool = True, fmt: str | None = None) -> Packing:
    """The packing in a file's bytes (UTF-8 text), its format found from the content unless ``fmt``.

    ``periodic``: a cell is required. Raises ValueError naming the format read and the line or
    the problem (not the file: the caller names the field).
    """
    try:
        text = blob.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"not UTF-8 text (byte {exc.start})") from None
    fmt = fmt or packing_format(text)
    parse = {"csv": parse_csv, "lammps": parse_lammps_data, "yade": parse_yade_text}[fmt]
    try:
        return checked(parse(text), periodic=periodic, rows=_ROWS[fmt])
    except ValueError as exc:
        raise ValueError(f"{exc} (read as {_NAMES[fmt]})") from None


def format_packing(p: Packing, fmt: str, *, density: float = 2600.0, rotate: bool = False) -> str:
    """The text of ``p`` in format ``fmt`` (``density`` [kg/m³]: LAMMPS' per-atom density when ``p``
    has no masses; ``rotate``: LAMMPS' restricted frame, see
    :func:`femdem_protocol.packing_lammps.restricted_frame`)."""
    if fmt == "csv":
        return format_packing_csv(p)
    if fmt == "lammps":
        return format_lammps_data(p, density=density, rotate=rotate)
    if fmt == "yade":
        return format_yade_text(p)
    raise ValueError(f"unknown packing format {fmt!r} (one of {', '.join(FORMATS)})")
