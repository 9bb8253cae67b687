"""DEM assemblies as VTU: discs as points (radius, velocity, rotation) and contacts as lines.

A contact across a periodic boundary is drawn from disc i to the periodic image of disc j, which
is added as an extra point, so that force chains look continuous at the cell boundary.
:func:`write_rve_vtk` writes a periodic cell's state (also a two-scale run's chosen Gauss points,
through the RVE engine's ``write_vtk``), :func:`write_specimen_vtk` a bounded specimen's discs and bonds.
"""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np

from femdem_protocol.paraview import write_vtu_atomic

from ..state import RveState

__all__ = ["write_discs_vtu", "write_contacts_vtu", "write_rve_vtk", "write_specimen_vtk"]


def _xyz(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.column_stack([x, np.zeros(len(x))])


def write_discs_vtu(
    path: Path,
    x: np.ndarray,
    r: np.ndarray,
    v: np.ndarray | None = None,
    theta: np.ndarray | None = None,
    omega: np.ndarray | None = None,
    cell: np.ndarray | None = None,
) -> Path:
    """Discs as vertices. x (n, 2) [m], r (n,) [m], v (n, 2) [m/s], theta (n,) [rad], omega (n,) [rad/s].

    ``cell`` (2, 2): the periodic cell h, columns a and b [m], written as the field data
    ``cell_vectors`` (2 tuples a, b of 3 components, z = 0) and ``cell_origin`` (0, 0, 0): ParaView
    shows them under *Field Data* (Information panel; spreadsheet view, *Attribute: Field Data*).
    In ParaView, a Glyph filter with a 2D circle source scaled by ``radius`` draws the discs.
    """
    n = len(r)
    data = {"radius": np.asarray(r, dtype=float), "diameter": 2.0 * np.asarray(r, dtype=float)}
    if v is not None:
        data["velocity"] = _xyz(v)
    if theta is not None:
        data["rotation"] = np.asarray(theta, dtype=float)
    if omega is not None:
        data["angular_velocity"] = np.asarray(omega, dtype=float)
    mesh = meshio.Mesh(_xyz(x), [("vertex", np.arange(n).reshape(-1, 1))], point_data=data)
    field = None
    if cell is not None:
        h = np.asarray(cell, dtype=float)
        field = {"cell_vectors": [[h[0, 0], h[1, 0], 0.0], [h[0, 1], h[1, 1], 0.0]], "cell_origin": [[0.0, 0.0, 0.0]]}
    return write_vtu_atomic(mesh, path, field_data=field)


def write_contacts_vtu(
    path: Path,
    x: np.ndarray,
    pairs: np.ndarray,
    branch: np.ndarray,
    fn: np.ndarray,
    bonded: np.ndarray | None = None,
    fs: np.ndarray | None = None,
) -> Path:
    """Contacts as line cells.

    Parameters
    ----------
    x : (n, 2) disc centres [m]
    pairs : (m, 2) disc indices (i, j)
    branch : (m, 2) branch vectors from centre i to the (image of) centre j [m]
    fn : (m,) normal force per metre thickness [N/m], positive compressive
    bonded : (m,) bool or None, whether the contact's cohesive bond is intact
    fs : (m,) tangential force [N/m] or None
    """
    x = np.asarray(x, dtype=float)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    m = len(pairs)
    ends = x[pairs[:, 0]] + np.asarray(branch, dtype=float).reshape(-1, 2)
    pts = np.vstack([_xyz(x), _xyz(ends)])
    lines = np.column_stack([pairs[:, 0], len(x) + np.arange(m)])
    cell_data = {
        "normal_force": [np.asarray(fn, dtype=float)],
        "abs_normal_force": [np.abs(np.asarray(fn, dtype=float))],
    }
    if bonded is not None:
        cell_data["bond_intact"] = [np.asarray(bonded, dtype=np.int8).astype(float)]
    if fs is not None:
        cell_data["tangential_force"] = [np.asarray(fs, dtype=float)]
    mesh = meshio.Mesh(
        pts, [("line", lines)] if m else [("line", np.zeros((0, 2), dtype=np.int64))], cell_data=cell_data
    )
    return write_vtu_atomic(mesh, path)


def write_rve_vtk(state: RveState, folder: Path, tag: str) -> tuple[Path, Path]:
    """Discs and contact network of an RVE state as two VTU files ``discs-TAG.vtu``, ``contacts-TAG.vtu``."""
    folder.mkdir(parents=True, exist_ok=True)
    x = (state.h @ state.s.T).T
    v = state.u
    discs = write_discs_vtu(folder / f"discs-{tag}.vtu", x, state.radius, v, state.theta, state.omega, cell=state.h)
    pi, pj = np.asarray(state.pi), np.asarray(state.pj)
    d = state.s[pj] + np.asarray(state.img, dtype=float) - state.s[pi]
    branch = (state.h @ d.T).T
    bonded = None if state.bonded is None else np.asarray(state.bonded).astype(bool)
    contacts = write_contacts_vtu(
        folder / f"contacts-{tag}.vtu",
        x,
        np.column_stack([pi, pj]),
        branch,
        np.asarray(state.fn),
        bonded,
        np.asarray(state.fs),
    )
    return discs, contacts


def write_specimen_vtk(folder: Path, tag: str, x, radius, v, bonds, alive, bond_fn) -> tuple[Path, Path]:
    """Discs and bonds (``bonded`` = intact) as ``discs-TAG.vtu`` and ``contacts-TAG.vtu``.

    x (n, 2) [m], radius (n,) [m], v (n, 2) [m/s] or None, bonds (nb, 2) disc indices,
    alive (nb,) bool, bond_fn (nb,) normal force of each bond [N/m].
    """
    folder.mkdir(parents=True, exist_ok=True)
    d = write_discs_vtu(folder / f"discs-{tag}.vtu", x, radius, v)
    branch = x[bonds[:, 1]] - x[bonds[:, 0]]
    c = write_contacts_vtu(folder / f"contacts-{tag}.vtu", x, bonds, branch, bond_fn, alive)
    return d, c
