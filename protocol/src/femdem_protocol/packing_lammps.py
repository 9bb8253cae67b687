"""LAMMPS data files (``read_data``) of ``atom_style sphere``: a packing in and out.

What is read: the header's atom count and box, either a restricted triclinic one::

    xlo xhi, ylo yhi, zlo zhi, [xy xz yz]     ->  a = (xhi − xlo, 0), b = (xy, yhi − ylo), origin (xlo, ylo)

or a general triclinic one (LAMMPS since April 2024: ``avec``, ``bvec``, ``cvec``, ``abc origin``;
``avec`` and ``bvec`` must lie in the xy plane), and the ``Atoms`` section, whose lines are::

    atom-ID atom-type diameter density x y z [ix iy iz]

(``Atoms # sphere``; another style named there is refused). Image flags shift a disc by
``ix a + iy b``; z, the type and the other sections (``Velocities``, ``Masses``, ...) are not
used. The per-atom density becomes a mass per disc ``m = density · 4/3 π r³`` (what LAMMPS'
sphere style makes of it, in 2d too). Units are SI (``units si``): lengths in m.

What is written (:func:`format_lammps_data`): the restricted box when the cell's first vector lies
on the x axis (``h[1, 0] = 0``, a prepared RVE), else the general one (old LAMMPS versions refuse
it: rotate the cell first); the z extent is ±d_max; ``Atoms # sphere`` with ids 1..n, type 1, the
diameter ``2r`` and the density that gives each disc its mass per metre (or ``density``), z = 0.
A non-periodic packing (a bounded specimen) gets its bounding box (use ``boundary f f p``).
With the origin at 0, as femdem writes it, a file read back gives the same floats bit for bit.
"""

from __future__ import annotations

import re

import numpy as np

from .packing_model import Packing, num

__all__ = ["parse_lammps_data", "format_lammps_data", "looks_like_lammps", "restricted_frame"]

_SECTION = re.compile(r"^[A-Z][A-Za-z ]*$")
_ATOMS_HEADER = re.compile(r"^\s*\d+\s+atoms\s*(#.*)?$", re.MULTILINE)
_ATOMS_SECTION = re.compile(r"^\s*Atoms\s*(#.*)?$", re.MULTILINE)
_BOX_KEYS = {"abc origin": 3, "xlo xhi": 2, "ylo yhi": 2, "zlo zhi": 2, "xy xz yz": 3}


def looks_like_lammps(text: str) -> bool:
    """Whether ``text`` has a LAMMPS data file's ``N atoms`` header line and ``Atoms`` section."""
    return bool(_ATOMS_HEADER.search(text) and _ATOMS_SECTION.search(text))


def _floats(tokens: list[str], k: int, count: int, what: str) -> list[float]:
    try:
        v = [float(t) for t in tokens[:count]]
    except ValueError:
        raise ValueError(f"line {k}: {what} must be numbers") from None
    if len(v) < count or not all(np.isfinite(v)):
        raise ValueError(f"line {k}: {what} needs {count} finite numbers")
    return v


def _header(lines: list[str]) -> tuple[dict[str, list[float]], int]:
    """The header keywords' values and the index of the first section line."""
    box: dict[str, list[float]] = {}
    for i in range(1, len(lines)):  # line 1 is the title
        t = lines[i].split("#", 1)[0].strip()
        if not t:
            continue
        if _SECTION.match(t):
            return box, i
        tok = t.split()
        key = next((k for k in _BOX_KEYS if t.endswith(k)), None)
        if key is not None:
            box[key] = _floats(tok, i + 1, _BOX_KEYS[key], f"the header line '{key}'")
        elif tok[0] in ("avec", "bvec", "cvec"):
            box[tok[0]] = _floats(tok[1:], i + 1, 3, f"the header line '{tok[0]}'")
        elif len(tok) == 2 and tok[1] == "atoms":
            box["atoms"] = _floats(tok, i + 1, 1, "the header line 'N atoms'")
    return box, len(lines)


def _cell(box: dict[str, list[float]]) -> tuple[np.ndarray, np.ndarray]:
    """The cell h (2, 2) and origin (2,) [m] of the header's box."""
    if "avec" in box or "bvec" in box:
        if not ("avec" in box and "bvec" in box):
            raise ValueError("a general triclinic box needs both 'avec' and 'bvec'")
        a, b = box["avec"], box["bvec"]
        if a[2] != 0.0 or b[2] != 0.0:
            raise ValueError("avec and bvec must lie in the xy plane (z component 0) for a 2D packing")
        origin = box.get("abc origin", [0.0, 0.0, 0.0])
        return np.array([[a[0], b[0]], [a[1], b[1]]]), np.array(origin[:2])
    if "xlo xhi" not in box or "ylo yhi" not in box:
        raise ValueError("the header has no box (xlo xhi, ylo yhi lines)")
    (xlo, xhi), (ylo, yhi) = box["xlo xhi"], box["ylo yhi"]
    xy = box.get("xy xz yz", [0.0])[0]
    return np.array([[xhi - xlo, xy], [0.0, yhi - ylo]]), np.array([xlo, ylo])


def _atoms_rows(lines: list[str], i: int, n: int) -> list[list[float]]:
    """The ``n`` lines of the ``Atoms`` section at or after line index ``i``, as numbers."""
    while i < len(lines) and lines[i].partition("#")[0].strip() != "Atoms":
        i += 1
    if i == len(lines):
        raise ValueError("no 'Atoms' section")
    style = lines[i].partition("#")[2].split()
    if style and style[0] != "sphere":
        raise ValueError(
            f"line {i + 1}: the Atoms section is atom_style {style[0]!r}; only atom_style sphere "
            "(id type diameter density x y z) is read"
        )
    rows: list[list[float]] = []
    for k in range(i + 1, len(lines)):
        t = lines[k].split("#", 1)[0].split()
        if len(rows) == n or (not t and rows):
            break
        if not t:
            continue
        if len(t) not in (7, 10) or (rows and len(t) != len(rows[0])):
            raise ValueError(
                f"line {k + 1}: an atom_style sphere line has 7 or 10 values "
                f"(id type diameter density x y z [ix iy iz]), the same on every line; got {len(t)}"
            )
        rows.append(_floats(t, k + 1, len(t), "an Atoms line"))
    if len(rows) != n:
        raise ValueError(f"the header says {n} atoms, the Atoms section has {len(rows)}")
    return rows


def parse_lammps_data(text: str) -> Packing:
    """The packing of a LAMMPS data file's text (``atom_style sphere``; unchecked)."""
    lines = text.splitlines()
    box, i = _header(lines)
    if "atoms" not in box:
        raise ValueError("the header has no 'N atoms' line")
    n = int(box["atoms"][0])
    h, origin = _cell(box)
    data = np.asarray(_atoms_rows(lines, i, n), dtype=float).reshape(n, -1)
    ids = data[:, 0]
    if np.any(ids != np.round(ids)):
        raise ValueError("atom ids must be integers")
    x = data[:, 4:6].copy()
    if data.shape[1] == 10 and np.any(data[:, 7:9] != 0.0):
        x = x + data[:, 7:8] * h[:, 0] + data[:, 8:9] * h[:, 1]
    radius = data[:, 2] / 2.0
    mass = data[:, 3] * (4.0 / 3.0 * np.pi * radius**3)
    return Packing(x, radius, h, origin, ids.astype(np.int64), mass)


def restricted_frame(p: Packing) -> Packing:
    """``p`` rotated (and reflected where needed) into LAMMPS' restricted triclinic frame: the cell
    ``h = Q R`` (QR, R with a positive diagonal) becomes R (a on the x axis, b above it), the centres
    ``R s`` with the reduced coordinates s wrapped into [0, 1). Not bit for bit: a rotation rounds."""
    if p.h is None:
        return p
    q, r = np.linalg.qr(p.h)
    r = np.sign(np.diag(r))[:, None] * r
    return Packing(p.reduced() @ r.T, p.radius, r, None, p.ids, p.mass)


def format_lammps_data(
    p: Packing, *, density: float = 2600.0, title: str = "femdem packing", rotate: bool = False
) -> str:
    """The data file of ``p`` (``atom_style sphere``, ``units si``); ``density`` [kg/m³] when
    ``p`` has no masses; ``rotate``: in the restricted frame (:func:`restricted_frame`), which
    every LAMMPS version reads and ``fix deform`` needs."""
    if rotate:
        p = restricted_frame(p)
    r = p.radius
    zh = 2.0 * float(r.max())
    if p.h is None:
        lo = (p.x - r[:, None]).min(axis=0)
        hi = (p.x + r[:, None]).max(axis=0)
        h, origin = np.diag(hi - lo), lo
    else:
        h, origin = p.h, p.corner()
    lines = [
        f"{title} (LAMMPS data file, atom_style sphere, units si; 2d: dimension 2)",
        "",
        f"{p.n} atoms",
        "1 atom types",
    ]
    if p.h is None:
        lines.append("# not periodic: the bounding box of the discs (boundary f f p)")
    if h[1, 0] == 0.0 and h[0, 0] > 0.0 and h[1, 1] > 0.0:
        lines += [
            f"{num(origin[0])} {num(origin[0] + h[0, 0])} xlo xhi",
            f"{num(origin[1])} {num(origin[1] + h[1, 1])} ylo yhi",
            f"{num(-zh)} {num(zh)} zlo zhi",
            f"{num(h[0, 1])} 0.0 0.0 xy xz yz",
        ]
    else:
        lines += [
            f"avec {num(h[0, 0])} {num(h[1, 0])} 0.0",
            f"bvec {num(h[0, 1])} {num(h[1, 1])} 0.0",
            f"cvec 0.0 0.0 {num(2.0 * zh)}",
            f"{num(origin[0])} {num(origin[1])} {num(-zh)} abc origin",
        ]
    lines += ["", "Atoms # sphere", ""]
    rho = np.full(p.n, float(density)) if p.mass is None else p.mass / (4.0 / 3.0 * np.pi * r**3)
    ids = np.arange(1, p.n + 1) if p.ids is None else p.ids
    lines += [
        f"{int(i)} 1 {num(2.0 * ri)} {num(q)} {num(xi)} {num(yi)} 0.0" for i, ri, q, (xi, yi) in zip(ids, r, rho, p.x)
    ]
    return "\n".join(lines) + "\n"
