"""Boundary conditions and loads: prescribed displacement programs, rollers, fixed faces, pressure and
traction on faces, point loads on nodes, a body force.

Pseudo-time t is dimensionless; a :class:`Program` maps t to a load factor, piecewise linear.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .mesh import Mesh

__all__ = [
    "Program",
    "DisplacementBC",
    "Pressure",
    "Traction",
    "PointLoad",
    "BodyForce",
    "fixed",
    "roller",
    "DirichletPartition",
]


@dataclass(frozen=True)
class Program:
    """Piecewise-linear load factor λ(t) through the points (times[i], factors[i]).

    Constant beyond the last time. The default is the ramp λ(t) = t on [0, 1].
    """

    times: Sequence[float] = (0.0, 1.0)
    factors: Sequence[float] = (0.0, 1.0)

    def __post_init__(self):
        if len(self.times) != len(self.factors) or np.any(np.diff(self.times) <= 0):
            raise ValueError("Program needs increasing times and as many factors")

    def __call__(self, t: float) -> float:
        return float(np.interp(t, self.times, self.factors))

    @property
    def breakpoints(self) -> np.ndarray:
        """The times where λ(t) has a kink (its slope changes, λ constant beyond the last time): a step
        ends on them. Times on a straight run of the program are not kinks (a constant program has none
        past its first time)."""
        t = np.asarray(self.times, dtype=float)
        if t.size < 2:
            return t
        slopes = np.append(np.diff(np.asarray(self.factors, dtype=float)) / np.diff(t), 0.0)
        return t[np.concatenate([[True], slopes[1:] != slopes[:-1]])]


@dataclass
class DisplacementBC:
    """Prescribed displacement of one component on a node set.

    Parameters
    ----------
    nodes : str or array of int
        Node-set name of the mesh, or node indices.
    component : int
        0 (x) or 1 (y).
    value : float or callable
        A float ū in m, applied as ū · program(t); or ``value(t, X) -> (n,)`` displacements in m for
        the reference coordinates X (n, 2) of the nodes (e.g. a rigid rotation, a linear field).
    program : Program
        Load-factor program (only used with a float value).
    """

    nodes: str | np.ndarray
    component: int
    value: float | Callable[[float, np.ndarray], np.ndarray] = 0.0
    program: Program = field(default_factory=Program)

    def values(self, t: float, X: np.ndarray) -> np.ndarray:
        if callable(self.value):
            return np.broadcast_to(np.asarray(self.value(t, X), dtype=float), (X.shape[0],))
        return np.full(X.shape[0], float(self.value) * self.program(t))


@dataclass
class Pressure:
    """Pressure p·program(t) in Pa on boundary edges (positive p pushes into the body).

    Parameters
    ----------
    edges : str or array of int, shape (n_edges, 2 or 3)
        Edge-set name or edges in element edge order.
    p : float
        Pa.
    follower : bool
        False: dead load on the reference faces (f = −p ∫ N n₀ dS); True: follower load on the
        current faces (f = −p ∫ N n da), with its (non-symmetric) load stiffness in K.
    """

    edges: str | np.ndarray
    p: float
    program: Program = field(default_factory=Program)
    follower: bool = False


@dataclass
class Traction:
    """Dead traction t·program(t) on boundary edges: a force per unit reference area, Pa.

    f_a = ∫ N_a t₀ dS₀ on the reference faces (a nominal traction: its direction and its magnitude per
    reference area stay fixed while the body deforms).

    Parameters
    ----------
    edges : str or array of int, shape (n_edges, 2 or 3)
        Edge-set name or edges in element edge order.
    t : (float, float) or callable
        (t_x, t_y), Pa; or ``t(X) -> (n, 2)`` tractions in Pa at reference points X (n, 2), m.
    """

    edges: str | np.ndarray
    t: tuple[float, float] | Callable[[np.ndarray], np.ndarray]
    program: Program = field(default_factory=Program)


@dataclass
class PointLoad:
    """Dead point force F·program(t) shared equally by the nodes of a node set.

    Parameters
    ----------
    nodes : str or array of int
        Node-set name or node indices (one node: all of F on it).
    force : (float, float)
        (F_x, F_y), the total force in N per metre of thickness (the system multiplies by its thickness).
    """

    nodes: str | np.ndarray
    force: tuple[float, float]
    program: Program = field(default_factory=Program)


@dataclass
class BodyForce:
    """Dead body force b·program(t) per unit reference volume, N/m³ (gravity: b = ρ g).

    f_a = ∫ N_a b₀ dV₀ over the reference body.
    """

    b: tuple[float, float]
    program: Program = field(default_factory=Program)


def fixed(nodes: str | np.ndarray) -> list[DisplacementBC]:
    """A fully fixed ("frictional") face: u_x = u_y = 0."""
    return [DisplacementBC(nodes, 0, 0.0), DisplacementBC(nodes, 1, 0.0)]


def roller(nodes: str | np.ndarray, component: int) -> list[DisplacementBC]:
    """A symmetry roller ("smooth" face): the normal component ``component`` is zero."""
    return [DisplacementBC(nodes, component, 0.0)]


def resolve_nodes(mesh: Mesh, nodes) -> np.ndarray:
    if isinstance(nodes, str):
        if nodes not in mesh.node_sets:
            raise KeyError(f"node set {nodes!r} not in mesh (have {sorted(mesh.node_sets)})")
        return np.asarray(mesh.node_sets[nodes], dtype=np.int64)
    return np.asarray(nodes, dtype=np.int64)


def resolve_edges(mesh: Mesh, edges) -> np.ndarray:
    if isinstance(edges, str):
        if edges not in mesh.edge_sets:
            raise KeyError(f"edge set {edges!r} not in mesh (have {sorted(mesh.edge_sets)})")
        return np.asarray(mesh.edge_sets[edges], dtype=np.int64)
    return np.asarray(edges, dtype=np.int64)


class DirichletPartition:
    """Split the dofs into prescribed and free ones and evaluate the prescribed values at t.

    A dof prescribed twice takes the value of the last condition.
    """

    def __init__(self, mesh: Mesh, bcs: Sequence[DisplacementBC]):
        self.mesh = mesh
        self._items = []
        dofs = []
        for bc in bcs:
            nodes = resolve_nodes(mesh, bc.nodes)
            if bc.component not in (0, 1):
                raise ValueError("component must be 0 or 1")
            d = 2 * nodes + bc.component
            self._items.append((bc, nodes, d))
            dofs.append(d)
        n_dof = 2 * mesh.n_nodes
        all_d = np.concatenate(dofs) if dofs else np.zeros(0, dtype=np.int64)
        self.prescribed = np.unique(all_d)
        mask = np.ones(n_dof, dtype=bool)
        mask[self.prescribed] = False
        self.free = np.flatnonzero(mask)
        self.n_dof = n_dof

    def values(self, t: float) -> np.ndarray:
        """Full-length vector with the prescribed displacements at t in the prescribed dofs."""
        u = np.zeros(self.n_dof)
        for bc, nodes, d in self._items:
            u[d] = bc.values(t, self.mesh.points[nodes])
        return u

    def breakpoints(self) -> np.ndarray:
        pts = [bc.program.breakpoints for bc, _, _ in self._items if not callable(bc.value)]
        return np.unique(np.concatenate(pts)) if pts else np.zeros(0)
