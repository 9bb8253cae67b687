"""Macro fields as VTU: the mesh with nodal displacement and element-averaged Gauss-point fields,
and the Gauss points themselves as a point cloud carrying every per-point field.

Tensors are written as 9-component (3×3, plane strain padded) arrays so ParaView shows them as
tensors; the out-of-plane component of F is 1 and of σ, P is written 0 (the macro problem is 2D).
"""

from __future__ import annotations

from pathlib import Path

import meshio
import numpy as np

from femdem_protocol.paraview import write_vtu_atomic

__all__ = ["write_macro_vtu", "write_gauss_vtu", "tensor9"]

_CELL_TYPE = {4: "quad", 8: "quad8", 9: "quad9", 3: "triangle", 6: "triangle6"}


def tensor9(t: np.ndarray, out_of_plane: float = 0.0) -> np.ndarray:
    """(n, 2, 2) in-plane tensors → (n, 9) row-major 3×3 with ``out_of_plane`` as the zz component."""
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    out = np.zeros((n, 3, 3))
    out[:, :2, :2] = t
    out[:, 2, 2] = out_of_plane
    return out.reshape(n, 9)


def _point_fields(fields: dict[str, np.ndarray], n: int) -> dict[str, np.ndarray]:
    out = {}
    for name, a in fields.items():
        a = np.asarray(a, dtype=float)
        if a.shape[0] != n:
            raise ValueError(f"{name}: has {a.shape[0]} rows, expected {n}")
        if a.ndim == 3 and a.shape[1:] == (2, 2):
            a = tensor9(a, 1.0 if name == "F" else 0.0)
        out[name] = a
    return out


def write_macro_vtu(
    path: Path,
    nodes: np.ndarray,
    cells: np.ndarray,
    displacement: np.ndarray,
    gauss_fields: dict[str, np.ndarray],
    points_per_cell: int,
) -> Path:
    """Write the mesh with point ``displacement`` and element averages of the Gauss-point fields.

    Parameters
    ----------
    nodes : (n, 2) reference coordinates [m]
    cells : (e, k) node indices, VTK ordering (corners counter-clockwise, then mid-side nodes)
    displacement : (n, 2) [m]
    gauss_fields : name → (e·g, ...) per Gauss point, element-major (element 0's g points first)
    points_per_cell : g, Gauss points per element
    """
    nodes = np.asarray(nodes, dtype=float)
    cells = np.asarray(cells, dtype=np.int64)
    e, k = cells.shape
    pts = np.column_stack([nodes, np.zeros(len(nodes))])
    disp = np.column_stack([np.asarray(displacement, dtype=float), np.zeros(len(nodes))])
    cell_data = {}
    for name, a in _point_fields(gauss_fields, e * points_per_cell).items():
        avg = a.reshape(e, points_per_cell, *a.shape[1:]).mean(axis=1)
        cell_data[name] = [avg]
    mesh = meshio.Mesh(pts, [(_CELL_TYPE[k], cells)], point_data={"displacement": disp}, cell_data=cell_data)
    return write_vtu_atomic(mesh, path)


def write_gauss_vtu(path: Path, points: np.ndarray, fields: dict[str, np.ndarray]) -> Path:
    """Write Gauss points (reference positions (g, 2) [m]) as vertices carrying ``fields``."""
    points = np.asarray(points, dtype=float)
    g = len(points)
    pts = np.column_stack([points, np.zeros(g)])
    mesh = meshio.Mesh(pts, [("vertex", np.arange(g).reshape(-1, 1))], point_data=_point_fields(fields, g))
    return write_vtu_atomic(mesh, path)
