"""Quadrilateral and triangle meshes: structured rectangles (optionally notched), quarter annuli, meshio import.

Lengths in metres. A mesh stores named node sets and edge sets (boundary edges, nodes in the
element's local edge order, so the reference outward normal is (dY, −dX)/dξ along the edge).
Triangle meshes of the structured builders split every quadrilateral along its diagonal from its
first to its third corner.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from femdem_protocol import detmath

__all__ = [
    "Mesh",
    "rectangle",
    "quarter_annulus",
    "quad4_to_quad8",
    "split_quads",
    "triangle3_to_triangle6",
    "read_mesh",
]


@dataclass
class Mesh:
    """Quadrilateral or triangle mesh.

    Attributes
    ----------
    points : ndarray, shape (n_nodes, 2)
        Reference coordinates X, m.
    cells : ndarray of int, shape (n_elements, 4, 8, 3 or 6)
        Connectivity, counter-clockwise corners first (meshio ``quad`` / ``quad8`` / ``triangle`` /
        ``triangle6`` ordering).
    cell_type : str
        ``"quad4"``, ``"quad8"``, ``"triangle3"`` or ``"triangle6"``.
    node_sets : dict[str, ndarray of int]
        Named node sets.
    edge_sets : dict[str, ndarray of int, shape (n_edges, 2 or 3)]
        Named sets of boundary edges.
    """

    points: np.ndarray
    cells: np.ndarray
    cell_type: str
    node_sets: dict = field(default_factory=dict)
    edge_sets: dict = field(default_factory=dict)

    def __post_init__(self):
        self.points = np.ascontiguousarray(self.points[:, :2], dtype=float)
        self.cells = np.ascontiguousarray(self.cells, dtype=np.int64)
        expected = _NODES[self.cell_type]
        if self.cells.shape[1] != expected:
            raise ValueError(f"{self.cell_type} cells need {expected} nodes, got {self.cells.shape[1]}")
        self._orient_ccw()

    @property
    def n_nodes(self) -> int:
        return int(self.points.shape[0])

    @property
    def n_elements(self) -> int:
        return int(self.cells.shape[0])

    def _orient_ccw(self) -> None:
        corners, flip = _ORIENT[self.cell_type]
        x = self.points[self.cells[:, :corners]]
        area2 = np.sum(x[:, :, 0] * np.roll(x[:, :, 1], -1, 1) - np.roll(x[:, :, 0], -1, 1) * x[:, :, 1], 1)
        bad = area2 < 0
        if np.any(bad):
            c = self.cells[bad]
            self.cells[bad] = c[:, flip]

    def boundary_edges(self) -> np.ndarray:
        """Edges that belong to exactly one element, shape (n_edges, 2 or 3), local edge order."""
        local = _local_edges(self.cell_type)
        edges = self.cells[:, local].reshape(-1, local.shape[1])
        key = np.sort(edges[:, :2], axis=1)
        _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        return edges[counts[inv.ravel()] == 1]

    def nodes_where(self, predicate: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Indices of nodes whose coordinates satisfy ``predicate(X) -> bool (n,)``."""
        return np.flatnonzero(predicate(self.points))

    def edges_where(self, predicate: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Boundary edges all of whose nodes satisfy ``predicate``."""
        edges = self.boundary_edges()
        ok = predicate(self.points)
        return edges[np.all(ok[edges], axis=1)]

    def add_set(self, name: str, predicate: Callable[[np.ndarray], np.ndarray]) -> None:
        """Add a node set and a boundary-edge set of the same name from a coordinate predicate."""
        self.node_sets[name] = self.nodes_where(predicate)
        self.edge_sets[name] = self.edges_where(predicate)


_NODES = {"quad4": 4, "quad8": 8, "triangle3": 3, "triangle6": 6}
#: corners of each cell type, and the node permutation that reverses a cell's orientation
_ORIENT = {
    "quad4": (4, [0, 3, 2, 1]),
    "quad8": (4, [0, 3, 2, 1, 7, 6, 5, 4]),
    "triangle3": (3, [0, 2, 1]),
    "triangle6": (3, [0, 2, 1, 5, 4, 3]),
}


def _local_edges(cell_type: str) -> np.ndarray:
    if cell_type == "quad4":
        return np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
    if cell_type == "quad8":
        return np.array([[0, 1, 4], [1, 2, 5], [2, 3, 6], [3, 0, 7]])
    if cell_type == "triangle3":
        return np.array([[0, 1], [1, 2], [2, 0]])
    return np.array([[0, 1, 3], [1, 2, 4], [2, 0, 5]])


def quad4_to_quad8(points: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Add a node at the middle of each (straight) edge of a Q4 mesh; return (points, cells8)."""
    local = _local_edges("quad4")
    edges = np.sort(cells[:, local].reshape(-1, 2), axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    mid = 0.5 * (points[uniq[:, 0]] + points[uniq[:, 1]])
    mid_ids = points.shape[0] + inv.reshape(-1, 4)
    return np.vstack([points, mid]), np.hstack([cells, mid_ids])


def split_quads(cells: np.ndarray) -> np.ndarray:
    """Split each quadrilateral (a, b, c, d) into the triangles (a, b, c) and (a, c, d); (2 n_el, 3)."""
    return np.stack([cells[:, [0, 1, 2]], cells[:, [0, 2, 3]]], axis=1).reshape(-1, 3)


def triangle3_to_triangle6(points: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Add a node at the middle of each (straight) edge of a T3 mesh; return (points, cells6)."""
    local = _local_edges("triangle3")
    edges = np.sort(cells[:, local].reshape(-1, 2), axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    mid = 0.5 * (points[uniq[:, 0]] + points[uniq[:, 1]])
    mid_ids = points.shape[0] + inv.reshape(-1, 3)
    return np.vstack([points, mid]), np.hstack([cells, mid_ids])


def _refine(points: np.ndarray, cells: np.ndarray, element: str) -> tuple[np.ndarray, np.ndarray]:
    """A Q4 mesh as ``element``: Q4 unchanged, Q8 with midside nodes, T3/T6 split along diagonals."""
    if element == "quad4":
        return points, cells
    if element == "quad8":
        return quad4_to_quad8(points, cells)
    if element == "triangle3":
        return points, split_quads(cells)
    if element == "triangle6":
        return triangle3_to_triangle6(points, split_quads(cells))
    raise ValueError(f"unknown element {element!r}")


def _grid(nx: int, ny: int, x0, x1, y0, y1):
    xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    pts = np.column_stack([X.ravel(), Y.ravel()])
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="xy")
    n0 = (j * (nx + 1) + i).ravel()
    cells = np.column_stack([n0, n0 + 1, n0 + nx + 2, n0 + nx + 1])
    return pts, cells


def _drop_unused(points, cells):
    used = np.unique(cells)
    new = -np.ones(points.shape[0], dtype=np.int64)
    new[used] = np.arange(used.size)
    return points[used], new[cells]


def rectangle(
    lx: float,
    ly: float,
    nx: int,
    ny: int,
    element: str = "quad4",
    *,
    origin: tuple[float, float] = (0.0, 0.0),
    notch: tuple[float, float] | None = None,
) -> Mesh:
    """Structured mesh of the rectangle [x0, x0+lx] × [y0, y0+ly].

    Parameters
    ----------
    lx, ly : float
        Side lengths, m.
    nx, ny : int
        Elements along x and y.
    element : {"quad4", "quad8", "triangle3", "triangle6"}
        Triangles: each grid cell split into two along its diagonal from (x, y) to (x + dx, y + dy).
    notch : (width, depth), optional
        Remove the elements whose centroid lies in a bottom notch centred at x0 + lx/2,
        |x − x0 − lx/2| < width/2, y < y0 + depth (three-point-bending beam). Choose ``nx`` so that
        the notch faces fall on grid lines.

    Returns
    -------
    Mesh
        With node/edge sets ``left``, ``right``, ``bottom``, ``top`` (and ``notch`` for a notched beam,
        ``corner_origin`` the node at (x0, y0)).
    """
    x0, y0 = origin
    pts, cells = _grid(nx, ny, x0, x0 + lx, y0, y0 + ly)
    if notch is not None:
        width, depth = notch
        c = pts[cells].mean(axis=1)
        inside = (np.abs(c[:, 0] - (x0 + 0.5 * lx)) < 0.5 * width) & (c[:, 1] < y0 + depth)
        cells = cells[~inside]
        pts, cells = _drop_unused(pts, cells)
    if element == "quad8":
        pts, cells = quad4_to_quad8(pts, cells)
    elif element != "quad4":
        pts, cells = _refine(pts, cells, element)
    mesh = Mesh(pts, cells, element)
    tol = 1e-9 * max(lx, ly)
    mesh.add_set("left", lambda X: np.abs(X[:, 0] - x0) < tol)
    mesh.add_set("right", lambda X: np.abs(X[:, 0] - x0 - lx) < tol)
    mesh.add_set("bottom", lambda X: np.abs(X[:, 1] - y0) < tol)
    mesh.add_set("top", lambda X: np.abs(X[:, 1] - y0 - ly) < tol)
    mesh.node_sets["corner_origin"] = mesh.nodes_where(
        lambda X: (np.abs(X[:, 0] - x0) < tol) & (np.abs(X[:, 1] - y0) < tol)
    )
    if notch is not None:
        width, depth = notch
        xm = x0 + 0.5 * lx
        mesh.add_set(
            "notch",
            lambda X: (
                (np.abs(np.abs(X[:, 0] - xm) - 0.5 * width) < tol) & (X[:, 1] < y0 + depth + tol)
                | (np.abs(X[:, 1] - y0 - depth) < tol) & (np.abs(X[:, 0] - xm) < 0.5 * width + tol)
            ),
        )
    return mesh


def quarter_annulus(a: float, b: float, nr: int, nt: int, element: str = "quad4") -> Mesh:
    """Quarter annulus a ≤ r ≤ b, 0 ≤ θ ≤ π/2 (nodes, including Q8 midside nodes, on exact arcs).

    Node/edge sets: ``inner`` (r = a), ``outer`` (r = b), ``x_axis`` (θ = 0, y = 0),
    ``y_axis`` (θ = π/2, x = 0).
    """
    pts, cells = _grid(nr, nt, a, b, 0.0, 0.5 * np.pi)
    if element == "quad8":
        pts, cells = quad4_to_quad8(pts, cells)
    elif element != "quad4":
        pts, cells = _refine(pts, cells, element)
    r, t = pts[:, 0], pts[:, 1]
    st, ct = detmath.sin_cos_array(np.ascontiguousarray(t, dtype=np.float64))
    xy = np.column_stack([r * ct, r * st])
    mesh = Mesh(xy, cells, element)
    tol = 1e-9 * b
    R = lambda X: np.hypot(X[:, 0], X[:, 1])  # noqa: E731
    mesh.add_set("inner", lambda X: np.abs(R(X) - a) < tol)
    mesh.add_set("outer", lambda X: np.abs(R(X) - b) < tol)
    mesh.add_set("x_axis", lambda X: np.abs(X[:, 1]) < tol)
    mesh.add_set("y_axis", lambda X: np.abs(X[:, 0]) < tol)
    return mesh


_MESHIO_TYPES = {"quad": "quad4", "quad8": "quad8", "triangle": "triangle3", "triangle6": "triangle6"}


def read_mesh(path: str) -> Mesh:
    """Read a mesh with meshio (e.g. Gmsh ``.msh``; ``quad``, ``quad8``, ``triangle`` or ``triangle6`` cells,
    one type per mesh).

    Line (``line``/``line3``) cells of named physical groups become edge sets and node sets of the
    same name (their orientation is taken from the elements, not from the file); named physical
    points (``vertex`` cells) become node sets.
    """
    import meshio

    m = meshio.read(path)
    blocks = [(i, b) for i, b in enumerate(m.cells) if b.type in _MESHIO_TYPES]
    if not blocks:
        raise ValueError(f"{path}: no quad, quad8, triangle or triangle6 cells (found {[b.type for b in m.cells]})")
    types = {b.type for _, b in blocks}
    if len(types) > 1:
        raise ValueError(f"{path}: mixed cell types {sorted(types)} are not supported (one of them per mesh)")
    cells = np.vstack([b.data for _, b in blocks])
    pts, cells = _drop_unused(np.asarray(m.points, dtype=float), cells)
    used = np.unique(np.vstack([b.data for _, b in blocks]))
    old_to_new = -np.ones(m.points.shape[0], dtype=np.int64)
    old_to_new[used] = np.arange(used.size)
    mesh = Mesh(pts, cells, _MESHIO_TYPES[types.pop()])
    boundary = mesh.boundary_edges()
    bkey = {tuple(sorted(e[:2])): e for e in boundary}
    for name, lines in _named_cells(m, 1, ("line", "line3")).items():
        lines = old_to_new[lines]
        if np.any(lines < 0):
            continue  # a line group on nodes not used by the elements
        edges = [bkey[k] for k in (tuple(sorted(ln[:2])) for ln in lines) if k in bkey]
        mesh.node_sets[name] = np.unique(lines)
        mesh.edge_sets[name] = np.array(edges, dtype=np.int64).reshape(-1, boundary.shape[1])
    for name, verts in _named_cells(m, 0, ("vertex",)).items():
        verts = old_to_new[verts]
        if name not in mesh.node_sets and not np.any(verts < 0):
            mesh.node_sets[name] = np.unique(verts)
    return mesh


def _named_cells(m, dim: int, kinds: tuple[str, ...]) -> dict:
    """Named groups of cells of the types ``kinds`` (of dimension ``dim``): Gmsh physical groups
    (field_data + gmsh:physical), or meshio cell sets."""
    out: dict = {}
    phys = m.cell_data.get("gmsh:physical")
    if phys is not None:
        for name, (tag, d) in ((k, v[:2]) for k, v in m.field_data.items()):
            if int(d) != dim:
                continue
            parts = [b.data[np.asarray(t) == tag] for b, t in zip(m.cells, phys) if b.type in kinds]
            parts = [p.reshape(p.shape[0], -1) for p in parts if p.size]
            if parts:
                out[name] = np.vstack(parts)
    for name, per_type in getattr(m, "cell_sets_dict", {}).items():
        parts = [
            np.vstack([b.data.reshape(b.data.shape[0], -1) for b in m.cells if b.type == ct])[idx]
            for ct, idx in per_type.items()
            if ct in kinds and len(idx)
        ]
        if parts and name not in out:
            out[name] = np.vstack(parts)
    return out
