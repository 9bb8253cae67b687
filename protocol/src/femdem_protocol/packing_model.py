"""A packing as the packing files hold it: disc centres and radii [m], and the periodic cell.

:class:`Packing` is what every reader of :mod:`femdem_protocol.packing_files` returns and every
writer takes. Positions are kept as the file gives them (not wrapped, not reduced), so that a
file written and read back gives the same floats bit for bit; :meth:`Packing.initial` turns them
into the ``(h, s, radius)`` start of an RVE preparation (reduced coordinates wrapped into [0, 1)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Packing", "checked", "numbers", "integer_ids", "cell_from_comment", "cell_comment", "num"]


@dataclass(frozen=True, eq=False)
class Packing:
    """Discs in the plane and, for a periodic packing, its cell.

    Attributes
    ----------
    x : (n, 2) disc centres [m].
    radius : (n,) radii [m].
    h : (2, 2) cell matrix, columns the cell vectors a and b [m]; None: not periodic (a bounded
        specimen).
    origin : (2,) corner of the cell [m] (reduced coordinates are taken from it).
    ids : (n,) integer disc ids as the file gives them, or None.
    mass : (n,) mass per metre thickness [kg/m] (LAMMPS' per-atom density; a snapshot's masses), or None.
    """

    x: np.ndarray
    radius: np.ndarray
    h: np.ndarray | None = None
    origin: np.ndarray | None = None
    ids: np.ndarray | None = None
    mass: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of discs."""
        return int(self.radius.shape[0])

    def corner(self) -> np.ndarray:
        """The cell's origin (2,) [m], zeros if none was given."""
        return np.zeros(2) if self.origin is None else np.asarray(self.origin, dtype=float)

    def reduced(self) -> np.ndarray:
        """Reduced coordinates ``s = h⁻¹ (x − origin)`` wrapped into [0, 1), (n, 2); needs a cell."""
        if self.h is None:
            raise ValueError("the packing has no periodic cell")
        x = self.x if self.origin is None else self.x - self.corner()
        return np.linalg.solve(self.h, x.T).T % 1.0

    def initial(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h (2, 2), s (n, 2), radius (n,))``: the start packing of an RVE preparation."""
        assert self.h is not None
        return self.h.copy(), self.reduced(), self.radius.copy()

    def diameter_range(self) -> tuple[float, float]:
        """Smallest and largest disc diameter [m]."""
        return 2.0 * float(self.radius.min()), 2.0 * float(self.radius.max())


def checked(p: Packing, *, periodic: bool = True, rows: str = "rows x,y,r") -> Packing:
    """``p`` if it is a usable packing; ValueError naming the problem otherwise.

    At least one disc, finite positive radii, finite positions, unique ids; with ``periodic``
    a cell is required and must not be degenerate. Discs with ids are put in id order.
    """
    if periodic and p.h is None:
        raise ValueError("missing '# cell: a_x a_y b_x b_y' header line")
    if p.h is not None and (not np.all(np.isfinite(p.h)) or abs(np.linalg.det(p.h)) <= 0.0):
        raise ValueError("degenerate cell")
    if p.n == 0:
        raise ValueError(f"no discs ({rows})")
    if not (np.all(np.isfinite(p.x)) and np.all(np.isfinite(p.radius))):
        raise ValueError("positions and radii must be finite numbers")
    if np.any(p.radius <= 0.0):
        raise ValueError("radii must be > 0")
    if p.ids is not None:
        uniq, counts = np.unique(p.ids, return_counts=True)
        if np.any(counts > 1):
            raise ValueError(f"disc id {int(uniq[counts > 1][0])} appears more than once")
        order = np.argsort(p.ids, kind="stable")
        if np.any(order != np.arange(p.n)):
            mass = None if p.mass is None else p.mass[order]
            return Packing(p.x[order], p.radius[order], p.h, p.origin, p.ids[order], mass)
    return p


def num(v: float) -> str:
    """``v`` as the shortest text that reads back as the same float (``repr``, at most 17 digits)."""
    return repr(float(v))


def numbers(tokens: list[str], k: int, count: int, what: str, at_least: bool = False) -> list[float]:
    """The ``count`` finite numbers of line ``k`` (``at_least``: the first ``count`` of more); ValueError
    naming the line and ``what`` otherwise."""
    if len(tokens) < count or (len(tokens) > count and not at_least):
        raise ValueError(f"line {k}: {what} needs {count} numbers, got {len(tokens)}")
    try:
        v = [float(q) for q in tokens[:count]]
    except ValueError:
        raise ValueError(f"line {k}: {what} must be numbers") from None
    if not all(np.isfinite(v)):
        raise ValueError(f"line {k}: {what} must be finite numbers")
    return v


def integer_ids(column: np.ndarray | None) -> np.ndarray | None:
    """An id column read as floats, as int64 (None for no column); ValueError if one is not an integer."""
    if column is None:
        return None
    if np.any(column != np.round(column)):
        raise ValueError("the id column must hold integers")
    return column.astype(np.int64)


def cell_from_comment(body: str, k: int) -> np.ndarray | None:
    """The cell h (2, 2) [m] of a comment ``cell: a_x a_y b_x b_y`` (``body``: the text after ``#``), else None."""
    if not body.lower().startswith("cell:"):
        return None
    v = numbers(body[5:].replace(",", " ").split(), k, 4, "'# cell: a_x a_y b_x b_y'")
    return np.array([[v[0], v[2]], [v[1], v[3]]])


def cell_comment(h: np.ndarray) -> str:
    """The ``# cell: a_x a_y b_x b_y`` line of cell ``h`` (columns a, b) [m]."""
    return "# cell: " + " ".join(num(v) for v in (h[0, 0], h[1, 0], h[0, 1], h[1, 1]))
